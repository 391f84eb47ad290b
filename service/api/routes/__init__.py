"""One router per resource, aggregated into :data:`api_router`."""

from fastapi import APIRouter

from service.api.routes import admin, examples, health, index, infer, metrics, trajectories, ui

api_router = APIRouter()
for module in (health, infer, trajectories, index, admin, metrics, examples, ui):
    api_router.include_router(module.router)
