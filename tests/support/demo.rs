//! Picks from the demo catalogue that the tests scan.

use tillway::domain::demo;
use tillway::domain::product::{Pricing, Product};

/// The demo's active per-unit products outside the restricted prefixes.
pub fn unit_products() -> Vec<Product> {
    demo::catalogue()
        .into_iter()
        .filter(|p| {
            matches!(p.pricing, Pricing::Unit(_))
                && p.active
                && p.gtin.restricted_prefix().is_none()
        })
        .collect()
}

/// The demo's bananas and the scale label code of 1,180 g of them.
pub fn bananas() -> (Product, String) {
    let p = demo::catalogue()
        .into_iter()
        .find(|p| p.name == "Bananas")
        .expect("demo bananas");
    let code = demo::code_to_scan(&p, &demo::label_layouts(), 1180).unwrap();
    (p, code.short_form().to_owned())
}
