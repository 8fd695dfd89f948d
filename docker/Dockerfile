# fleetd: build on Debian bookworm, run on a slim bookworm with only the runtime libraries.
FROM debian:bookworm AS build
RUN apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
      g++ cmake ninja-build ccache libboost1.81-dev nlohmann-json3-dev libsqlite3-dev libspdlog-dev \
      libmimalloc-dev libcli11-dev libssl-dev googletest libgtest-dev libgmock-dev ca-certificates && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY . .
RUN cmake -S . -B /build -G Ninja -DCMAKE_BUILD_TYPE=Release -DBUILD_TESTING=OFF \
 && cmake --build /build --target fleetd fleetctl fleetsim

FROM debian:bookworm-slim
RUN apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
      libsqlite3-0 libspdlog1.10 libfmt9 libmimalloc2.0 libssl3 curl && rm -rf /var/lib/apt/lists/*
COPY --from=build /build/server/fleetd /build/clients/fleetctl /build/clients/fleetsim /usr/local/bin/
COPY config /etc/fleetd
RUN useradd --system --home /var/lib/fleetd fleetd && mkdir -p /var/lib/fleetd && chown fleetd /var/lib/fleetd
USER fleetd
EXPOSE 8080
# with TLS configured (tls_cert_file) the port answers https only; -k: the check is on loopback
HEALTHCHECK CMD curl -fs http://127.0.0.1:8080/healthz || curl -fsk https://127.0.0.1:8080/healthz || exit 1
ENTRYPOINT ["fleetd", "--listen", "0.0.0.0", "--port", "8080", "--db", "/var/lib/fleetd/fleetd.db", \
            "--world", "/etc/fleetd/worlds/paper-6x6.json"]
