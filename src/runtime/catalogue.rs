//! The catalogue in memory: every product by GTIN, kept coherent with the `product` table,
//! and code resolution (`GET /api/v1/codes/{code}`, scans) against it.
//!
//! Reads take a short `std::sync::RwLock` read section and clone an `Arc`; writes go to the
//! database first and then to the map, one at a time (an async mutex orders them), so the map
//! never holds a value the database does not. One server per database is assumed.

use std::collections::HashMap;
use std::sync::{Arc, RwLock};

use serde::Serialize;
use tokio::sync::Mutex;

use crate::db::{self, Db};
use crate::domain::gtin::{
    CodeError, CodeErrorKind, Gtin, Item, LabelLayouts, Resolution, resolve,
};
use crate::domain::money::{Minor, weighed_price};
use crate::domain::product::{Pricing, Product};
use crate::error::ApiError;

/// Longest code accepted before any parsing (a GTIN-14 plus generous whitespace).
pub const MAX_CODE_CHARS: usize = 32;

/// A code resolved to a product with the price a scan would charge for one unit.
#[derive(Debug, Clone, Serialize)]
pub struct Resolved {
    /// How the code was read.
    #[serde(flatten)]
    pub resolution: Resolution,
    /// The catalogue product.
    pub product: Product,
    /// Price of one unit, or of the labelled item (embedded price or weight × price per kg).
    pub line_total_minor: Minor,
}

/// The product cache and the store's label layouts. Cheap to clone.
#[derive(Debug, Clone)]
pub struct Catalogue {
    /// GTIN → product. Never held across an await.
    products: Arc<RwLock<HashMap<Gtin, Arc<Product>>>>,
    /// Orders writers, so the database and the map see writes in the same order.
    writer: Arc<Mutex<()>>,
    layouts: Arc<LabelLayouts>,
}

impl Catalogue {
    /// Loads every product.
    pub async fn load(db: &Db, layouts: LabelLayouts) -> Result<Self, sqlx::Error> {
        let all = db::products::all(db).await?;
        let map = all.into_iter().map(|p| (p.gtin, Arc::new(p))).collect();
        Ok(Self {
            products: Arc::new(RwLock::new(map)),
            writer: Arc::new(Mutex::new(())),
            layouts: Arc::new(layouts),
        })
    }

    /// The store's label layouts.
    pub fn layouts(&self) -> &LabelLayouts {
        &self.layouts
    }

    /// How many products there are.
    pub fn len(&self) -> usize {
        self.products
            .read()
            .unwrap_or_else(|e| e.into_inner())
            .len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The product with this GTIN.
    pub fn get(&self, gtin: &Gtin) -> Option<Arc<Product>> {
        self.products
            .read()
            .unwrap_or_else(|e| e.into_inner())
            .get(gtin)
            .cloned()
    }

    /// Codes of up to `limit` products a shopper can scan as they are: active, priced per unit
    /// (weighed products need a scale label), in GTIN order.
    pub fn codes(&self, limit: usize) -> Vec<String> {
        let map = self.products.read().unwrap_or_else(|e| e.into_inner());
        let mut codes: Vec<String> = map
            .values()
            .filter(|p| p.active && p.gtin.restricted_prefix().is_none())
            .filter(|p| matches!(p.pricing, crate::domain::product::Pricing::Unit(_)))
            .map(|p| p.gtin.as_str().to_owned())
            .collect();
        codes.sort_unstable();
        codes.truncate(limit);
        codes
    }

    /// Creates or replaces a product; `true` when it is new.
    pub async fn put(&self, db: &Db, product: Product) -> Result<bool, ApiError> {
        let _order = self.writer.lock().await;
        db::products::upsert_all(db, std::slice::from_ref(&product), db::now_ms()).await?;
        let old = self
            .products
            .write()
            .unwrap_or_else(|e| e.into_inner())
            .insert(product.gtin, Arc::new(product));
        Ok(old.is_none())
    }

    /// Creates or replaces many products in one transaction: all or none.
    pub async fn put_all(&self, db: &Db, products: Vec<Product>) -> Result<usize, ApiError> {
        let _order = self.writer.lock().await;
        db::products::upsert_all(db, &products, db::now_ms()).await?;
        let n = products.len();
        let mut map = self.products.write().unwrap_or_else(|e| e.into_inner());
        for p in products {
            map.insert(p.gtin, Arc::new(p));
        }
        Ok(n)
    }

    /// Deletes a product (404 when there is none).
    pub async fn delete(&self, db: &Db, gtin: &Gtin) -> Result<(), ApiError> {
        let _order = self.writer.lock().await;
        if !db::products::delete(db, gtin).await? {
            return Err(ApiError::not_found("product", gtin));
        }
        self.products
            .write()
            .unwrap_or_else(|e| e.into_inner())
            .remove(gtin);
        Ok(())
    }

    /// Resolves what a scanner read to a product that may be sold, with its price.
    ///
    /// 422 for malformed codes, failed check digits and non-product codes (coupons, shelf
    /// labels) and for labels that do not fit the product; 404 for unknown products.
    pub fn resolve(&self, code: &str) -> Result<Resolved, ApiError> {
        if code.chars().count() > MAX_CODE_CHARS {
            return Err(ApiError::Invalid(format!(
                "code too long: at most {MAX_CODE_CHARS} characters"
            )));
        }
        let resolution = resolve(code, &self.layouts).map_err(code_error)?;
        let gtin = resolution.item.gtin();
        let product = self
            .get(&gtin)
            .ok_or_else(|| ApiError::not_found("product", gtin))?;
        if !product.active {
            return Err(ApiError::Invalid(format!(
                "{} is not on sale: ask staff",
                product.name
            )));
        }
        let line_total_minor = match (resolution.item, product.pricing) {
            (Item::Product { .. }, Pricing::Unit(p)) => p,
            (Item::Product { .. }, Pricing::PerKg(_)) => {
                return Err(ApiError::Invalid(format!(
                    "{} is sold by weight: weigh it and scan the scale's label",
                    product.name
                )));
            }
            (Item::PriceEmbedded { price_minor, .. }, _) => price_minor,
            (Item::WeightEmbedded { weight_g: 0, .. }, _) => {
                return Err(ApiError::Invalid(
                    "the label shows a weight of 0 g: weigh the item again".into(),
                ));
            }
            (Item::WeightEmbedded { weight_g, .. }, Pricing::PerKg(per_kg)) => {
                weighed_price(weight_g, per_kg)
                    .map_err(|_| ApiError::Invalid("weighed price out of range".into()))?
            }
            (Item::WeightEmbedded { .. }, Pricing::Unit(_)) => {
                return Err(ApiError::Invalid(format!(
                    "{} is sold per piece, not by weight: ask staff",
                    product.name
                )));
            }
        };
        Ok(Resolved {
            resolution,
            product: (*product).clone(),
            line_total_minor,
        })
    }
}

/// Maps a code error to its 422 with the message a scanner screen shows.
pub fn code_error(e: CodeError) -> ApiError {
    match e.kind() {
        CodeErrorKind::Malformed | CodeErrorKind::BadCheckDigit | CodeErrorKind::NotAProduct => {
            ApiError::Invalid(e.to_string())
        }
    }
}
