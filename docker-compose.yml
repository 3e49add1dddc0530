# The service with Redis (AOF persistence), Prometheus scraping it and Grafana with the
# latency and fallback dashboard from deploy/grafana. `docker compose up`, then
# http://localhost:8080/docs (REST), localhost:50051 (gRPC), http://localhost:3000 (Grafana).
services:
  olsf:
    build: .
    image: olsf-service:latest
    environment:
      OLSF_REDIS_URL: redis://redis:6379/0
      OLSF_POLICY: ${OLSF_POLICY:-bq-order}
      OLSF_API_KEY: ${OLSF_API_KEY:-}
    ports:
      - "8080:8080"
      - "50051:50051"
    depends_on:
      redis:
        condition: service_healthy
    restart: unless-stopped

  redis:
    image: redis:7-alpine
    command: ["redis-server", "--appendonly", "yes", "--appendfsync", "everysec"]
    volumes:
      - redis-data:/data
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      timeout: 3s
      retries: 10
    restart: unless-stopped

  prometheus:
    image: prom/prometheus:v3.5.0
    volumes:
      - ./deploy/prometheus/prometheus.yml:/etc/prometheus/prometheus.yml:ro
    ports:
      - "9090:9090"
    depends_on:
      - olsf

  grafana:
    image: grafana/grafana:12.1.0
    environment:
      GF_AUTH_ANONYMOUS_ENABLED: "true"
      GF_AUTH_ANONYMOUS_ORG_ROLE: Viewer
    volumes:
      - ./deploy/grafana/provisioning:/etc/grafana/provisioning:ro
      - ./deploy/grafana/dashboards:/var/lib/grafana/dashboards:ro
    ports:
      - "3000:3000"
    depends_on:
      - prometheus

volumes:
  redis-data:
