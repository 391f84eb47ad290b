"""HTTP layer: dependencies (:mod:`service.api.deps`) and one router per resource (:mod:`service.api.routes`)."""
