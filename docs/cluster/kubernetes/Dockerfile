# An image for the job files in this folder: the `formation` binary on the PATH and the
# repository's scenarios in /opt/formation/scenarios. Build from the repository's root:
#   docker build -f docs/cluster/kubernetes/Dockerfile -t formation:latest .
FROM rust:1.89-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release -p formation-cli

FROM debian:bookworm-slim
COPY --from=build /src/target/release/formation /usr/local/bin/formation
COPY scenarios /opt/formation/scenarios
WORKDIR /data
ENTRYPOINT []
