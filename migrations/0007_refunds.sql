-- Refunds: money given back on lines of a paid bill (issue 13). Portable subset of SQLite and
-- PostgreSQL, as 0001.
--
-- `refund`: one row per refund, keyed by the cashier's idempotency key `refund_id`. The money
-- out is recorded with how it went back (`method`, `amount_minor`), where (`till`, when the
-- request said) and by whom (`actor`, the JSON of domain::actor::Actor), so the day's report can
-- sum refunds per till and method. Its receipt is the `receipt` row of kind `refund` whose
-- `source_id` is the `refund_id` (migration 0006), written in the same transaction.
--
-- `refund_line`: units of a bill line given back, with their money, the line's VAT rate and
-- what the receipt shows of it (name, weight, unit price as sold); `bill_id` repeated so that
-- what a bill's lines have given back is one indexed sum; `position` keeps the asked order.
--
-- `refund_vat`: the refund's VAT per rate (cumulative over the bill's refunds, see
-- domain::refund), kept as computed so that its receipt never changes.
--
-- db::refunds::record writes all three in ONE transaction that first locks the bill's row
-- (`update bill … where id = $1 and state = 'paid'`): two refunds of one bill take turns, and
-- the second reads what the first gave back before it decides (PostgreSQL: the row lock, under
-- read committed each later statement sees the first's commit; SQLite: the write lock).

create table refund (
    refund_id     text primary key,
    bill_id       bigint not null references bill (id),
    method        text not null check (method in ('card', 'cash')),
    amount_minor  bigint not null check (amount_minor >= 0),
    reason        text not null,
    till          bigint,
    actor         text,
    created_ms    bigint not null
);

create index refund_bill on refund (bill_id, created_ms);
create index refund_day on refund (created_ms, till, method);

create table refund_line (
    refund_id     text not null references refund (refund_id),
    bill_id       bigint not null references bill (id),
    line          bigint not null,
    quantity      bigint not null check (quantity >= 1),
    amount_minor  bigint not null check (amount_minor >= 0),
    vat_rate_bp   bigint not null,
    name          text not null,
    weight_g      bigint,
    unit_price_minor bigint,
    position      bigint not null,
    primary key (refund_id, line)
);

create index refund_line_bill on refund_line (bill_id, line);

create table refund_vat (
    refund_id     text not null references refund (refund_id),
    vat_rate_bp   bigint not null,
    gross_minor   bigint not null,
    vat_minor     bigint not null,
    net_minor     bigint not null,
    primary key (refund_id, vat_rate_bp)
);
