# One image for the server and the workers: `regrow serve` or `regrow worker`.
FROM python:3.11-slim

# Where pip should also look (for example an index of CPU-only torch wheels, to keep the
# image small); empty: PyPI only.
ARG PIP_EXTRA_INDEX_URL=
ENV PIP_EXTRA_INDEX_URL=${PIP_EXTRA_INDEX_URL} \
    PIP_NO_CACHE_DIR=1 \
    PYTHONUNBUFFERED=1

WORKDIR /app
COPY pyproject.toml README.md ./
COPY core core
COPY server server
COPY worker worker
COPY regrow regrow
COPY web web
RUN pip install ".[server,worker]"

RUN useradd --create-home regrow && mkdir -p /data && chown regrow /data
USER regrow
EXPOSE 8000
CMD ["regrow", "serve"]
