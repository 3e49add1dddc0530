"""The service's settings, one class, read from ``OLSF_*`` environment variables.

Embedded defaults run a complete service on loopback with no other server; the class
refuses settings that would be unsafe in production (``OLSF_ENV=production`` without an
API key or without Redis).
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, SecretStr, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from olsf.policies.learned.model_store import DEFAULT_STORE
from olsf.service.schemas import MAX_REQUEST_BYTES


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="OLSF_", extra="ignore")

    env: Literal["dev", "production"] = "dev"
    host: str = "127.0.0.1"
    port: int = Field(8080, ge=0, le=65535, description="REST port (0: any free port)")
    grpc_port: int = Field(50051, ge=0, le=65535, description="gRPC port (0: any free port)")
    policy: str = Field(
        "bq-order",
        min_length=1,
        description="a policy of the registry: bq-order (the best measured, the default), csgh, bq, mappo, ippo, "
        "csgh-v1, g3, r3",
    )
    warehouse_policies: str = Field(
        "bq-order,bq,mappo,ippo,csgh,csgh-family,csgh-v1,g3,r3",
        description="the policies a registration may choose for its warehouse (its `policy`), comma-separated; a "
        "learned one also on any channel of the model store (bq-order@NAME); empty: none, every warehouse decides "
        "with `policy`. Not cpsat-rh by default: its solves cost what the deadline allows, on every decision",
    )
    model_store: str = Field(
        default_factory=lambda: str(DEFAULT_STORE),
        description="the model store (default: the one installed with the package, wherever the service starts)",
    )
    intra_op_threads: int = Field(1, ge=1, le=64, description="onnxruntime threads per model run")
    deadline_ms: float = Field(50.0, gt=0, le=60_000, description="default deadline of one decision, all stages")
    redis_url: str | None = Field(
        None,
        pattern=r"^(redis|rediss|unix)://",
        description="redis://host:port/db; unset: in-process store, not durable",
    )
    api_key: SecretStr | None = Field(None, description="when set, every mutating call must carry it")
    idempotency_ttl_s: int = Field(86_400, ge=60, description="how long a request_id is remembered")
    concurrent_decisions: int = Field(1, ge=1, le=64, description="decisions run at once in the process (others queue)")
    grpc_workers: int = Field(32, ge=1, le=1024)
    max_request_bytes: int = Field(
        MAX_REQUEST_BYTES,
        ge=2**16,
        le=2**30,
        description="the largest request body (REST: 413) or message (gRPC: RESOURCE_EXHAUSTED) taken in",
    )
    workers: int = Field(
        1, ge=1, le=64, description="service processes over one Redis, sharing the REST port (docs/service.md)"
    )
    owner_lease_s: float = Field(
        5.0,
        ge=0.2,
        le=300,
        description="with --workers: how long a warehouse stays its owner process's after its last heartbeat "
        "(a killed owner's warehouses are taken over within it; docs/service.md)",
    )
    snapshot_every: int = Field(
        500,
        ge=0,
        description="log entries between snapshots of a warehouse's state (recovery replays the tail after the "
        "newest); 0: none",
    )
    log_level: Literal["debug", "info", "warning", "error"] = "info"

    @model_validator(mode="after")
    def _safe_in_production(self) -> Settings:
        if self.workers > 1 and not self.redis_url:
            raise ValueError("OLSF_WORKERS > 1 needs OLSF_REDIS_URL: the workers share their warehouses through it")
        if self.env == "production":
            if self.api_key is None or not self.api_key.get_secret_value():
                raise ValueError("OLSF_ENV=production needs OLSF_API_KEY: mutating calls must be authenticated")
            if not self.redis_url:
                raise ValueError(
                    "OLSF_ENV=production needs OLSF_REDIS_URL: the in-process store loses every warehouse on restart"
                )
        return self
