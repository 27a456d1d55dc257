# One image for the server and the workers: `regrow serve` or `regrow worker`.
# The image installs the built wheel, as a user's machine would, not the checkout.

FROM python:3.11-slim AS build
WORKDIR /src
COPY pyproject.toml README.md ./
COPY core core
COPY server server
COPY worker worker
COPY regrow regrow
COPY web web
RUN pip wheel --no-deps --wheel-dir /wheels .

FROM python:3.11-slim
# Where pip should also look (for example an index of CPU-only torch wheels, to keep the
# image small); empty: PyPI only.
ARG PIP_EXTRA_INDEX_URL=
ENV PIP_EXTRA_INDEX_URL=${PIP_EXTRA_INDEX_URL} \
    PIP_NO_CACHE_DIR=1 \
    PYTHONUNBUFFERED=1
COPY --from=build /wheels /wheels
RUN pip install "$(ls /wheels/regrow-*.whl)[server,worker]" && rm -r /wheels

RUN useradd --create-home regrow && mkdir -p /data && chown regrow /data
USER regrow
WORKDIR /home/regrow
EXPOSE 8000
CMD ["regrow", "serve"]
