-- Cashier accounts (browser login) and their sessions.
-- Only an argon2id PHC string of each password and the SHA-256 of each session secret are
-- stored. Portable subset of SQLite and PostgreSQL, as 0001.

create table cashier_account (
    id             bigint primary key,
    username       text not null unique,
    password_hash  text not null,
    created_ms     bigint not null,
    updated_ms     bigint not null
);

create table cashier_session (
    id             bigint primary key,
    account        bigint not null references cashier_account (id),
    secret_sha256  text not null unique,
    created_ms     bigint not null,
    expires_ms     bigint not null,
    ended_ms       bigint
);

create index cashier_session_account on cashier_session (account);
