//! The living store's durable state: the latest trip record per trolley, its pose, and the till
//! queues (migration 0005). `runtime::trips::DbTripStore` is the fleet's `TripStore` over it.
//!
//! A record replaces the trolley's previous one (upsert); the queues are one row. Poses are
//! saved twice: with every record, and by [`save_poses`] between records (see
//! `runtime::live`), so a restart puts a moving trolley back near where it was.

use crate::domain::fleet::{Pose, TripRecord};
use crate::domain::till_queue::TillQueues;

use super::{Db, now_ms};

const UPSERT_TRIP: &str = "insert into trip_state \
     (trolley, record, seq, pose_x, pose_y, heading_rad, updated_ms) \
     values ($1, $2, $3, $4, $5, $6, $7) \
     on conflict (trolley) do update set record = excluded.record, seq = excluded.seq, \
     pose_x = excluded.pose_x, pose_y = excluded.pose_y, heading_rad = excluded.heading_rad, \
     updated_ms = excluded.updated_ms";
const UPSERT_QUEUES: &str = "insert into till_queues (id, queues, updated_ms) values (1, $1, $2) \
     on conflict (id) do update set queues = excluded.queues, updated_ms = excluded.updated_ms";
const UPDATE_POSE: &str = "update trip_state set pose_x = $2, pose_y = $3, heading_rad = $4, updated_ms = $5 \
     where trolley = $1 and updated_ms < $5";
const TRIPS: &str = "select record, pose_x, pose_y, heading_rad from trip_state order by trolley";
const QUEUES: &str = "select queues from till_queues where id = 1";

/// Replaces trolley `r.trolley`'s record.
pub async fn save_trip(db: &Db, r: &TripRecord) -> Result<(), sqlx::Error> {
    let text = serde_json::to_string(r).map_err(|e| sqlx::Error::Encode(Box::new(e)))?;
    sqlx::query(UPSERT_TRIP)
        .bind(i64::from(r.trolley))
        .bind(text)
        .bind(i64::try_from(r.seq).unwrap_or(i64::MAX))
        .bind(f64::from(r.pose.x))
        .bind(f64::from(r.pose.y))
        .bind(f64::from(r.pose.heading_rad))
        .bind(now_ms())
        .execute(db.pool())
        .await?;
    Ok(())
}

/// Replaces the till queues.
pub async fn save_queues(db: &Db, q: &TillQueues) -> Result<(), sqlx::Error> {
    let text = serde_json::to_string(q).map_err(|e| sqlx::Error::Encode(Box::new(e)))?;
    sqlx::query(UPSERT_QUEUES)
        .bind(text)
        .bind(now_ms())
        .execute(db.pool())
        .await?;
    Ok(())
}

/// Updates the saved poses of trolleys that have a record, in one transaction: poses taken at
/// `taken_ms` [unix ms], each written only over a row older than that. A record saved after the
/// poses were taken (a trolley parking between the snapshot and this write) keeps its own,
/// newer pose: written unconditionally, the snapshot's older one put a parked trolley back
/// 0.3 m short of its spot after a restart.
pub async fn save_poses(db: &Db, poses: &[(u32, Pose)], taken_ms: i64) -> Result<(), sqlx::Error> {
    if poses.is_empty() {
        return Ok(());
    }
    let now = taken_ms;
    let mut tx = db.pool().begin().await?;
    for (n, p) in poses {
        sqlx::query(UPDATE_POSE)
            .bind(i64::from(*n))
            .bind(f64::from(p.x))
            .bind(f64::from(p.y))
            .bind(f64::from(p.heading_rad))
            .bind(now)
            .execute(&mut *tx)
            .await?;
    }
    tx.commit().await
}

/// Every saved record (its pose the latest saved) and the queues, for `Fleet::restore`.
pub async fn load(db: &Db) -> Result<(Vec<TripRecord>, Option<TillQueues>), sqlx::Error> {
    let rows: Vec<(String, f64, f64, f64)> = sqlx::query_as(TRIPS).fetch_all(db.pool()).await?;
    let mut records = Vec::with_capacity(rows.len());
    for (text, x, y, heading) in rows {
        let mut r: TripRecord =
            serde_json::from_str(&text).map_err(|e| sqlx::Error::Decode(Box::new(e)))?;
        r.pose = Pose {
            x: x as _,
            y: y as _,
            heading_rad: heading as _,
            speed_mps: 0.0,
        };
        records.push(r);
    }
    let queues: Option<(String,)> = sqlx::query_as(QUEUES).fetch_optional(db.pool()).await?;
    let queues = queues
        .map(|(t,)| serde_json::from_str(&t).map_err(|e| sqlx::Error::Decode(Box::new(e))))
        .transpose()?;
    Ok((records, queues))
}
