//! A paid bill's sale receipt, put together from what the database holds: the bill (replayed
//! from its log), its receipt row (number and time, written in the payment's transaction) and
//! the store's settings. The layout is `domain::receipt`'s.

use crate::db::{self, Db};
use crate::domain::bill::BillState;
use crate::domain::receipt::{Receipt, ReceiptError};
use crate::runtime::bills::{self, WriterError};

/// The store as its receipts show it.
#[derive(Debug, Clone)]
pub struct StoreConfig {
    /// `TILLWAY_STORE_NAME`, `TILLWAY_STORE_ADDRESS` (`;` starts a new line) and
    /// `TILLWAY_STORE_VAT_NUMBER`.
    pub info: crate::domain::receipt::StoreInfo,
    /// `TILLWAY_STORE_TIME_ZONE`: an IANA name (default `Europe/Berlin`); receipt times are
    /// shown in it. The zone data is built into the binary (jiff's bundled tzdb), so a
    /// server's own `/usr/share/zoneinfo` does not matter.
    pub time_zone: jiff::tz::TimeZone,
}

/// Why there is no receipt to show.
#[derive(Debug, thiserror::Error)]
pub enum ReceiptsError {
    /// No bill has this id, or it cannot be read.
    #[error(transparent)]
    Bill(#[from] WriterError),
    /// The bill is not paid.
    #[error(transparent)]
    NotPaid(#[from] ReceiptError),
    /// A paid bill without its receipt row (a bug: both are written in one transaction).
    #[error("paid bill {0} has no receipt")]
    Missing(i64),
    /// The stored time is out of range.
    #[error("receipt of bill {bill}: bad time {created_ms}")]
    BadTime {
        /// The bill.
        bill: i64,
        /// The stored time [unix ms].
        created_ms: i64,
    },
    /// The database failed.
    #[error(transparent)]
    Db(#[from] sqlx::Error),
}

/// The time format of a receipt: `2026-12-18 07:15 CET`.
const TIME_FORMAT: &str = "%Y-%m-%d %H:%M %Z";

/// `ms` as local date and time in `store`'s zone (see [`TIME_FORMAT`]).
pub fn local_time(store: &StoreConfig, ms: i64) -> Option<String> {
    let t = jiff::Timestamp::from_millisecond(ms).ok()?;
    Some(
        t.to_zoned_datetime(store.time_zone.clone())
            .strftime(TIME_FORMAT)
            .to_string(),
    )
}

/// The sale receipt of bill `bill_id`.
pub async fn sale(db: &Db, store: &StoreConfig, bill_id: i64) -> Result<Receipt, ReceiptsError> {
    let bill = bills::stored(db, bill_id).await?;
    if bill.view.state != BillState::Paid {
        return Err(ReceiptError::NotPaid {
            bill: bill_id,
            state: bill.view.state,
        }
        .into());
    }
    let row = db::receipts::sale_of_bill(db, bill_id)
        .await?
        .ok_or(ReceiptsError::Missing(bill_id))?;
    let issued = local_time(store, row.created_ms).ok_or(ReceiptsError::BadTime {
        bill: bill_id,
        created_ms: row.created_ms,
    })?;
    Ok(Receipt::new(
        row.number,
        bill_id,
        bill.trolley,
        issued,
        bill.view,
    )?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn times_are_shown_in_the_store_zone() {
        let mut store = StoreConfig {
            info: crate::domain::receipt::StoreInfo {
                name: "s".into(),
                address: String::new(),
                vat_number: String::new(),
            },
            time_zone: jiff::tz::TimeZone::get("Europe/Berlin").unwrap(),
        };
        // 2026-12-18 06:15:00 UTC = 07:15 in Berlin (CET, UTC+1 in winter).
        let ms = 1_797_574_500_000;
        assert_eq!(local_time(&store, ms).unwrap(), "2026-12-18 07:15 CET");
        store.time_zone = jiff::tz::TimeZone::get("UTC").unwrap();
        assert_eq!(local_time(&store, ms).unwrap(), "2026-12-18 06:15 UTC");
        // Summer time: 2026-07-01 10:00 UTC = 12:00 CEST.
        store.time_zone = jiff::tz::TimeZone::get("Europe/Berlin").unwrap();
        assert_eq!(
            local_time(&store, 1_782_900_000_000).unwrap(),
            "2026-07-01 12:00 CEST"
        );
    }
}
