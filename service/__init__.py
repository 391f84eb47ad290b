"""The DME inference service (FastAPI): ``create_app(settings)`` in :mod:`service.main`.

    DME_ARTIFACT=artifacts/default python -m service          # or: dme serve --artifact artifacts/default

Routes live in :mod:`service.api.routes` (one router per resource); settings in :mod:`service.config`.
"""
