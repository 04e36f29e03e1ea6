-- Who did what (issue 13), continued: who opened or closed a till and who stored a map version.
-- Portable subset of SQLite and PostgreSQL, as 0001; `actor` is the JSON of
-- domain::actor::Actor, as in migration 0008.
--
-- `store_map.actor`: who stored that version (the seeded demo map: the system; NULL: from
-- before this migration).
-- `till_event`: every accepted till open and close, in order (`seq`, one more than the highest,
-- taken in the inserting statement as store_map's version is; a collision retries, see
-- db::tills), with its actor: the till state shows the latest. The tills' open flags themselves
-- stay where the fleet keeps them (`till_queues`); this is their audit trail.

alter table store_map add column actor text;

create table till_event (
    seq         bigint primary key,
    till        bigint not null,
    action      text not null check (action in ('open', 'close')),
    actor       text not null,
    created_ms  bigint not null
);

create index till_event_till on till_event (till, seq);
