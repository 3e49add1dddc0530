apiVersion: 1
providers:
  - name: olsf
    folder: OLSF
    type: file
    options:
      path: /var/lib/grafana/dashboards
