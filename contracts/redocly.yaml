# Redocly's recommended rules for the served openapi.json (make contracts).
extends:
  - recommended
rules:
  # /healthz, /readyz and /metrics have no client error to report: a probe either answers or not.
  operation-4xx-response: off
