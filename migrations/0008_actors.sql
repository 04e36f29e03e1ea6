-- Who did what (issue 13): the actor of every bill event.
-- Portable subset of SQLite and PostgreSQL, as 0001; `actor` is the JSON of
-- domain::actor::Actor (`{"kind":"cashier","username":"anna"}`, `{"kind":"device",…}`, …).
--
-- `bill_event.actor`: beside the event, not in its JSON, so the bill's fold (domain::bill) stays
-- what it was; NULL on rows written before this migration (shown as not recorded). A `paid`
-- event also kept its actor in its JSON before (migration 0006's receipts read it there).

alter table bill_event add column actor text;
