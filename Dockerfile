# One image for both programs; the compose file picks the command.
FROM python:3.11-slim
WORKDIR /app
# torch first, CPU build, so the project's torch requirement is met without a CUDA download.
RUN pip install --no-cache-dir torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu
COPY pyproject.toml README.md ./
COPY sim_server sim_server
COPY manager_agent manager_agent
COPY protocol protocol
COPY experiments experiments
COPY benchmarks benchmarks
RUN pip install --no-cache-dir ".[manager]"
# Mount points of docker-compose.yml: results (sim-server), checkpoints (SAC manager) and the
# Zenoh configs with their credentials, which are mounted, never baked into the image.
RUN mkdir -p /results /checkpoints /deploy
ENV PYTHONUNBUFFERED=1
ENTRYPOINT []
