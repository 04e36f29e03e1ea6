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

/// Cheap per-unit products without an age limit (below the 50.00 high-value default).
pub fn plain_products() -> Vec<Product> {
    demo::catalogue()
        .into_iter()
        .filter(|p| {
            matches!(p.pricing, Pricing::Unit(m) if m.0 < 1_000)
                && p.active
                && p.min_age.is_none()
                && p.gtin.restricted_prefix().is_none()
        })
        .collect()
}

/// The first of [`plain_products`].
pub fn plain() -> Product {
    plain_products()
        .into_iter()
        .next()
        .expect("a cheap plain product in the demo catalogue")
}

/// An 18+ per-unit product below 50.00.
pub fn adult() -> Product {
    demo::catalogue()
        .into_iter()
        .find(|p| {
            p.min_age == Some(18)
                && p.active
                && matches!(p.pricing, Pricing::Unit(m) if m.0 < 5_000)
                && p.gtin.restricted_prefix().is_none()
        })
        .expect("an 18+ product in the demo catalogue")
}

/// What a scanner reads off `p`: its GTIN's short form.
pub fn code(p: &Product) -> String {
    p.gtin.short_form().to_owned()
}
