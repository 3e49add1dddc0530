global:
  scrape_interval: 5s
scrape_configs:
  - job_name: olsf
    metrics_path: /metrics
    static_configs:
      - targets: ["olsf:8080"]
