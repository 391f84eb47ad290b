"""Python client of the DME inference service (httpx + numpy only).

from dme_client import DMEClient
with DMEClient("http://localhost:8000") as c:
    print(c.infer("scene.ply", "Pull the handle").steps[0].best.waypoints_scene.positions)
"""

from dme_client.client import AsyncDMEClient, DMEClient, SensorOptions, encode_cloud
from dme_client.errors import (
    BadGatewayError,
    BadRequestError,
    ConflictError,
    DMEConnectionError,
    DMEError,
    DMEServerError,
    DMETimeoutError,
    ForbiddenError,
    GatewayTimeoutError,
    InternalServerError,
    NotFoundError,
    PayloadTooLargeError,
    PoorFitError,
    RequestTimeoutError,
    ServiceUnavailableError,
    TooManyRequestsError,
    UnauthorizedError,
    UnsupportedMediaTypeError,
    ValidationError,
)
from dme_client.models import (
    Confidence,
    Fit,
    GraspFit,
    IndexInfo,
    LibraryTrajectory,
    PartResult,
    ReloadResult,
    SceneResult,
    Segment,
    StepResult,
    TrajectoryHit,
    Waypoints,
)

__all__ = [
    "AsyncDMEClient",
    "BadGatewayError",
    "BadRequestError",
    "Confidence",
    "ConflictError",
    "DMEClient",
    "DMEConnectionError",
    "DMEError",
    "DMEServerError",
    "DMETimeoutError",
    "Fit",
    "ForbiddenError",
    "GatewayTimeoutError",
    "GraspFit",
    "IndexInfo",
    "InternalServerError",
    "LibraryTrajectory",
    "NotFoundError",
    "PartResult",
    "PayloadTooLargeError",
    "PoorFitError",
    "ReloadResult",
    "RequestTimeoutError",
    "SceneResult",
    "Segment",
    "SensorOptions",
    "ServiceUnavailableError",
    "StepResult",
    "TooManyRequestsError",
    "TrajectoryHit",
    "UnauthorizedError",
    "UnsupportedMediaTypeError",
    "ValidationError",
    "Waypoints",
    "encode_cloud",
]
__version__ = "0.1.0"
