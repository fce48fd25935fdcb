# The snowfall binary in a small image, for farm/k8s/render-job.yaml (or any
# container runtime). From the repository's root:
#
#   docker build -f farm/Dockerfile -t snowfall:latest .
#   docker run --rm -v "$PWD/out:/shot" snowfall:latest render /opt/snowfall/configs/quickstart.toml --out /shot/quickstart
#
# Stage 1 builds with the locked dependencies; the version it reports (and that the
# scene marker records) names the git commit when .git is in the build context.
FROM rust:1-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release --locked --bin snowfall

# Stage 2: the binary, and the shipped scenes under /opt/snowfall/configs.
FROM debian:bookworm-slim
COPY --from=build /src/target/release/snowfall /usr/local/bin/snowfall
COPY --from=build /src/configs /opt/snowfall/configs
WORKDIR /shot
ENTRYPOINT ["snowfall"]
CMD ["--help"]
