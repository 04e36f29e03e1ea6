# tillway against PostgreSQL: `docker compose up --build`, then open http://127.0.0.1:8080.
# The demo credentials are written to the `tillway-data` volume
# (`docker compose exec tillway cat /var/lib/tillway/demo-credentials.json`).
# Every setting is documented in docs/configuration.md; the names are the same as for `tillway serve`.
name: tillway

services:
  postgres:
    image: postgres:16-bookworm
    environment:
      POSTGRES_USER: tillway
      POSTGRES_PASSWORD: tillway
      POSTGRES_DB: tillway
    volumes:
      - postgres-data:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U tillway -d tillway"]
      interval: 5s
      timeout: 3s
      retries: 20
    restart: unless-stopped

  tillway:
    build:
      context: .
      dockerfile_inline: |
        FROM rust:1.95-bookworm AS build
        WORKDIR /src
        COPY . .
        RUN cargo build --release --locked --bin tillway

        FROM debian:bookworm-slim
        RUN apt-get update \
         && apt-get install -y --no-install-recommends ca-certificates curl \
         && rm -rf /var/lib/apt/lists/*
        COPY --from=build /src/target/release/tillway /usr/local/bin/tillway
        COPY --from=build /src/static /usr/share/tillway/static
        RUN useradd --system --home /var/lib/tillway tillway \
         && mkdir -p /var/lib/tillway && chown tillway /var/lib/tillway
        USER tillway
        EXPOSE 8080
        ENTRYPOINT ["/usr/local/bin/tillway", "serve"]
    depends_on:
      postgres:
        condition: service_healthy
    environment:
      TILLWAY_BIND: 0.0.0.0:8080
      TILLWAY_DATA_DIR: /var/lib/tillway
      TILLWAY_PUBLIC_URL: http://127.0.0.1:8080
      TILLWAY_STATIC_DIR: /usr/share/tillway/static
      DATABASE_URL: postgres://tillway:tillway@postgres:5432/tillway
      TILLWAY_DEMO: "1"
      TILLWAY_DEMO_PRODUCTS: "0"
      TILLWAY_CURRENCY: EUR
      TILLWAY_DB_MAX_CONNECTIONS: "8"
      TILLWAY_SHUTDOWN_GRACE_MS: "10000"
      RUST_LOG: tillway=info,tower_http=info
      TILLWAY_LOG_FORMAT: json
    ports:
      - "127.0.0.1:8080:8080"
    volumes:
      - tillway-data:/var/lib/tillway
    stop_signal: SIGTERM
    stop_grace_period: 15s
    healthcheck:
      test: ["CMD", "curl", "-fsS", "http://127.0.0.1:8080/api/v1/ready"]
      interval: 5s
      timeout: 3s
      retries: 20
      start_period: 10s
    restart: unless-stopped

volumes:
  postgres-data:
  tillway-data:
