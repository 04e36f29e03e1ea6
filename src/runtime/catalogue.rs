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
use crate::domain::gtin::{CodeError, Gtin, Item, LabelLayouts, Resolution, resolve};
use crate::domain::money::{Minor, weighed_price};
use crate::domain::product::{Pricing, Product};

/// Longest code accepted before any parsing (a GTIN-14 plus generous whitespace).
pub const MAX_CODE_CHARS: usize = 32;

/// Why the catalogue refused: a code that is no product code, a product it does not have or
/// may not sell as scanned, or a failed write. The messages are short enough for a scanner.
#[derive(Debug, thiserror::Error)]
pub enum CatalogueError {
    /// More than [`MAX_CODE_CHARS`] characters, refused before any parsing.
    #[error("code too long: at most {MAX_CODE_CHARS} characters")]
    CodeTooLong,
    /// Malformed, a failed check digit, or not a product code (a coupon, a shelf label).
    #[error(transparent)]
    Code(#[from] CodeError),
    /// No product has this GTIN.
    #[error("product `{0}` not found")]
    UnknownProduct(Gtin),
    /// The product is taken off sale.
    #[error("{0} is not on sale: ask staff")]
    NotOnSale(String),
    /// A weighed product scanned by its bare code.
    #[error("{0} is sold by weight: weigh it and scan the scale's label")]
    SoldByWeight(String),
    /// A scale label showing 0 g.
    #[error("the label shows a weight of 0 g: weigh the item again")]
    ZeroWeight,
    /// Weight × price per kg does not fit the money type.
    #[error("weighed price out of range")]
    PriceOutOfRange,
    /// A weight label on a product sold per piece.
    #[error("{0} is sold per piece, not by weight: ask staff")]
    SoldPerPiece(String),
    /// The database refused or failed the write.
    #[error(transparent)]
    Db(#[from] sqlx::Error),
}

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
    pub async fn put(&self, db: &Db, product: Product) -> Result<bool, CatalogueError> {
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
    pub async fn put_all(&self, db: &Db, products: Vec<Product>) -> Result<usize, CatalogueError> {
        let _order = self.writer.lock().await;
        db::products::upsert_all(db, &products, db::now_ms()).await?;
        let n = products.len();
        let mut map = self.products.write().unwrap_or_else(|e| e.into_inner());
        for p in products {
            map.insert(p.gtin, Arc::new(p));
        }
        Ok(n)
    }

    /// Deletes a product ([`CatalogueError::UnknownProduct`] when there is none).
    pub async fn delete(&self, db: &Db, gtin: &Gtin) -> Result<(), CatalogueError> {
        let _order = self.writer.lock().await;
        if !db::products::delete(db, gtin).await? {
            return Err(CatalogueError::UnknownProduct(*gtin));
        }
        self.products
            .write()
            .unwrap_or_else(|e| e.into_inner())
            .remove(gtin);
        Ok(())
    }

    /// Reads `code` as the store's scanners do: its length, then the GTIN or in-store label
    /// (no catalogue lookup).
    pub fn read(&self, code: &str) -> Result<Resolution, CatalogueError> {
        if code.chars().count() > MAX_CODE_CHARS {
            return Err(CatalogueError::CodeTooLong);
        }
        Ok(resolve(code, &self.layouts)?)
    }

    /// Reads `code` ([`Catalogue::read`]) and finds its product, whatever its state.
    pub fn find(&self, code: &str) -> Result<(Resolution, Arc<Product>), CatalogueError> {
        let resolution = self.read(code)?;
        let gtin = resolution.item.gtin();
        let product = self
            .get(&gtin)
            .ok_or(CatalogueError::UnknownProduct(gtin))?;
        Ok((resolution, product))
    }

    /// Resolves what a scanner read to a product that may be sold, with its price.
    ///
    /// Refuses malformed codes, failed check digits and non-product codes (coupons, shelf
    /// labels), unknown products, and labels that do not fit the product.
    pub fn resolve(&self, code: &str) -> Result<Resolved, CatalogueError> {
        let (resolution, product) = self.find(code)?;
        if !product.active {
            return Err(CatalogueError::NotOnSale(product.name.clone()));
        }
        let line_total_minor = match (resolution.item, product.pricing) {
            (Item::Product { .. }, Pricing::Unit(p)) => p,
            (Item::Product { .. }, Pricing::PerKg(_)) => {
                return Err(CatalogueError::SoldByWeight(product.name.clone()));
            }
            (Item::PriceEmbedded { price_minor, .. }, _) => price_minor,
            (Item::WeightEmbedded { weight_g: 0, .. }, _) => {
                return Err(CatalogueError::ZeroWeight);
            }
            (Item::WeightEmbedded { weight_g, .. }, Pricing::PerKg(per_kg)) => {
                weighed_price(weight_g, per_kg).map_err(|_| CatalogueError::PriceOutOfRange)?
            }
            (Item::WeightEmbedded { .. }, Pricing::Unit(_)) => {
                return Err(CatalogueError::SoldPerPiece(product.name.clone()));
            }
        };
        Ok(Resolved {
            resolution,
            product: (*product).clone(),
            line_total_minor,
        })
    }
}
