-- Receipts: one number sequence per store, with no gap and no repeat.
-- Portable subset of SQLite and PostgreSQL, as 0001.
--
-- `receipt_counter`: the last number handed out, one row per store (this server runs one store:
-- row 1). A receipt takes its number with `update receipt_counter set last_number =
-- last_number + 1 where store = $1 returning last_number` in the SAME transaction that writes
-- what it is the receipt of (db::bills::commit_batch for a sale): the row lock serializes
-- concurrent writers on PostgreSQL, the write lock does on SQLite, and a rollback (or a crash
-- before the commit) gives the number back with everything else, so no gap can open.
--
-- `receipt`: every receipt handed out. `kind` is `sale` (the payment of bill `bill_id`) or
-- `refund` (money given back on bill `bill_id`, the sale it names). `source_id` is the
-- idempotency key of what the receipt is for: the sale's `payment_id`, a refund's `refund_id`;
-- a bill has at most one sale receipt.

create table receipt_counter (
    store        bigint primary key,
    last_number  bigint not null
);

create table receipt (
    store       bigint not null,
    number      bigint not null,
    kind        text not null check (kind in ('sale', 'refund')),
    bill_id     bigint not null references bill (id),
    source_id   text,
    created_ms  bigint not null,
    primary key (store, number)
);

create unique index receipt_sale on receipt (bill_id) where kind = 'sale';
create unique index receipt_source on receipt (kind, source_id);
create index receipt_bill on receipt (bill_id);

-- Bills paid before this migration get their receipts, numbered in the order they were paid.
insert into receipt (store, number, kind, bill_id, source_id, created_ms)
select 1, row_number() over (order by created_ms, bill_id), 'sale', bill_id, payment_id, created_ms
from bill_event where kind = 'paid';

insert into receipt_counter (store, last_number) select 1, count(*) from receipt;
