"""What the app holds for its lifetime: settings, registry, Redis client, producer Celery app."""

from __future__ import annotations

from dataclasses import dataclass

import redis
from celery import Celery

from backend.core.config import Settings
from backend.db import Database


@dataclass
class AppState:
    settings: Settings
    db: Database
    redis: redis.Redis
    celery: Celery
