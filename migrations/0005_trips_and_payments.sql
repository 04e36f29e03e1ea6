-- The living store's durable state (runtime::fleet::store::TripStore over the database, see
-- db::trips) and the payment index.
--
-- `trip_state`: the latest runtime::fleet::TripRecord per trolley as JSON, plus its pose in
-- columns that a periodic pose save updates between records (db::trips::save_poses).
-- `till_queues`: one row (id 1), the JSON of domain::till_queue::TillQueues.
-- `bill_event.payment_id`: a `paid` event's idempotency key, unique over every bill, so a
-- retried payment is found after its bill retired and after a restart.

alter table bill_event add column payment_id text;

create unique index bill_event_payment_id on bill_event (payment_id);

create table trip_state (
    trolley     bigint primary key references trolley (number),
    record      text not null,
    seq         bigint not null,
    pose_x      double precision not null,
    pose_y      double precision not null,
    heading_rad double precision not null,
    updated_ms  bigint not null
);

create table till_queues (
    id          bigint primary key,
    queues      text not null,
    updated_ms  bigint not null
);
