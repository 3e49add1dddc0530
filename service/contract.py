"""``python -m olsf.service.contract``: the REST contract as published, on stdout.

The OpenAPI document of a deployment with an API key (the one that asks most of a client),
built from the app itself, so what is linted (``make contracts``) and what clients are
generated from is exactly what ``GET /openapi.json`` serves.
"""

from __future__ import annotations

import json
import logging


def openapi(api_key: str | None = "a-key") -> dict:
    from olsf.service.rest import create_app
    from olsf.service.server import build_service
    from olsf.service.settings import Settings

    logging.getLogger("olsf.service").setLevel(logging.ERROR)  # the in-process store's warning is not news here
    return create_app(build_service(Settings(policy="csgh")), api_key).openapi()


if __name__ == "__main__":
    print(json.dumps(openapi(), indent=2))
