# The OLSF decision service: REST on 8080, gRPC on 50051. No torch: inference is onnxruntime.
FROM python:3.11-slim AS build
WORKDIR /src
COPY pyproject.toml constraints.txt README.md ./
# Every folder the olsf namespace maps (pyproject's package-dir); training/ installs but
# cannot import here: torch is not in the image.
COPY simulator/ simulator/
COPY stages/ stages/
COPY features/ features/
COPY policies/ policies/
COPY training/ training/
COPY proto/ proto/
COPY service/ service/
COPY cli/ cli/
COPY viewer/ viewer/
# the served versions of the heads install as package data (pyproject's package-data), and
# the service finds them beside its packages
COPY model_store/ model_store/
RUN python -m venv /opt/olsf \
 && /opt/olsf/bin/pip install --no-cache-dir --upgrade pip \
 && /opt/olsf/bin/pip install --no-cache-dir -c constraints.txt '.[serve]' \
 && ! /opt/olsf/bin/python -c "import torch" 2>/dev/null

FROM python:3.11-slim
RUN useradd --create-home --uid 10001 olsf
COPY --from=build /opt/olsf /opt/olsf
WORKDIR /app
USER olsf
ENV PATH=/opt/olsf/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    OLSF_HOST=0.0.0.0 \
    OLSF_PORT=8080 \
    OLSF_GRPC_PORT=50051
EXPOSE 8080 50051
HEALTHCHECK --interval=10s --timeout=3s --start-period=20s --retries=3 \
  CMD python -c "import urllib.request,sys; sys.exit(urllib.request.urlopen('http://127.0.0.1:8080/healthz', timeout=2).status != 200)"
CMD ["olsf", "serve"]
