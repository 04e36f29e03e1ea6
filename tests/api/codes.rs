//! `GET /api/v1/codes/{code}`: every symbology, in-store labels, and refusals with reasons.

use serde_json::json;
use tillway::domain::gtin::{Gtin, LabelLayouts, expand_upc_e, label_code};

use crate::products::product;
use crate::support::{TestApp, on_both};

on_both!(
    resolves_every_symbology,
    decodes_in_store_labels,
    refuses_with_a_reason
);

async fn put(app: &TestApp, body: serde_json::Value) {
    let g = body["gtin"].as_str().unwrap().to_owned();
    let r = app
        .call(
            "PUT",
            &format!("/api/v1/products/{g}"),
            Some(&app.admin()),
            Some(body),
        )
        .await;
    assert!(r.status == 201 || r.status == 200, "{}", r.text);
}

async fn resolves_every_symbology(app: TestApp) {
    put(&app, product("4006381333931", "Water", 49)).await;
    put(&app, product("96385074", "Gum", 99)).await;
    put(&app, product("036000291452", "Tissues", 250)).await;
    put(&app, product("10012345678902", "Case of tins", 1200)).await;
    let upc_a = expand_upc_e("04252614").unwrap();
    put(&app, product(&upc_a, "Cola can", 89)).await;
    let s = app.scanner(1);
    for (code, symbology, gtin, price) in [
        ("4006381333931", "ean13", "04006381333931", 49),
        ("96385074", "ean8", "00000096385074", 99),
        ("036000291452", "upc_a", "00036000291452", 250),
        ("0036000291452", "ean13", "00036000291452", 250),
        ("10012345678902", "gtin14", "10012345678902", 1200),
        ("04252614", "upc_e", &format!("00{upc_a}"), 89),
    ] {
        let r = app.get(&format!("/api/v1/codes/{code}"), &s).await;
        assert_eq!(r.status, 200, "{code}: {}", r.text);
        assert_eq!(r.body["symbology"], symbology, "{code}");
        assert_eq!(r.body["gtin"], gtin, "{code}");
        assert_eq!(r.body["kind"], "product");
        assert_eq!(r.body["line_total_minor"], price, "{code}");
    }
}

async fn decodes_in_store_labels(app: TestApp) {
    let layouts = LabelLayouts::default();
    let price_layout = layouts.get("20").unwrap();
    let weight_layout = layouts.get("23").unwrap();
    let deli_base = label_code(price_layout, 12345, 0).unwrap();
    let cheese_base = label_code(weight_layout, 54321, 0).unwrap();
    put(&app, product(deli_base.short_form(), "Deli salad", 0)).await;
    put(
        &app,
        json!({"gtin": cheese_base.short_form(), "name": "Emmental", "price_per_kg_minor": 1990, "vat_rate_bp": 700}),
    )
    .await;
    let s = app.scanner(2);
    let label = label_code(price_layout, 12345, 349).unwrap();
    let r = app
        .get(&format!("/api/v1/codes/{}", label.short_form()), &s)
        .await;
    assert_eq!(r.status, 200, "{}", r.text);
    assert_eq!(r.body["kind"], "price_embedded");
    assert_eq!(r.body["gtin"], deli_base.as_str());
    assert_eq!(r.body["price_minor"], 349);
    assert_eq!(r.body["line_total_minor"], 349);
    let label = label_code(weight_layout, 54321, 1234).unwrap();
    let r = app
        .get(&format!("/api/v1/codes/{}", label.short_form()), &s)
        .await;
    assert_eq!(r.status, 200, "{}", r.text);
    assert_eq!(r.body["kind"], "weight_embedded");
    assert_eq!(r.body["weight_g"], 1234);
    // 1234 g × 19.90/kg = 24.5566 → 2456 (half-up)
    assert_eq!(r.body["line_total_minor"], 2456);
    // The base code itself reads as a label of 0 g.
    let r = app
        .get(&format!("/api/v1/codes/{}", cheese_base.short_form()), &s)
        .await;
    assert_eq!(r.status, 422);
    assert!(r.body["detail"].as_str().unwrap().contains("weight"));
    // A per-kg product with an ordinary code cannot be sold without a scale label.
    put(
        &app,
        json!({"gtin": "4006381333931", "name": "Loose apples", "price_per_kg_minor": 299, "vat_rate_bp": 700}),
    )
    .await;
    let r = app.get("/api/v1/codes/4006381333931", &s).await;
    assert_eq!(r.status, 422);
    assert!(
        r.body["detail"]
            .as_str()
            .unwrap()
            .contains("sold by weight"),
        "{}",
        r.text
    );
}

async fn refuses_with_a_reason(app: TestApp) {
    put(&app, product("4006381333931", "Water", 49)).await;
    let mut inactive = product("96385074", "Recalled gum", 99);
    inactive["active"] = json!(false);
    put(&app, inactive).await;
    let s = app.scanner(1);
    let long = "1".repeat(40);
    let coupon = Gtin::with_check_digit(&[0, 9, 9, 1, 2, 3, 4, 5, 6, 7, 8, 9, 0])
        .unwrap()
        .short_form()
        .to_owned();
    for (code, want) in [
        ("4006381333932", 422),
        ("40063813339x1", 422),
        ("12345", 422),
        (long.as_str(), 422),
        (coupon.as_str(), 422),
        ("96385074", 422),
        ("5901234123457", 404),
    ] {
        let r = app.get(&format!("/api/v1/codes/{code}"), &s).await;
        assert_eq!(r.status, want, "{code}: {}", r.text);
        assert!(!r.body["detail"].as_str().unwrap().is_empty());
    }
    let r = app.get(&format!("/api/v1/codes/{coupon}"), &s).await;
    assert!(
        r.body["detail"].as_str().unwrap().contains("coupon"),
        "{}",
        r.text
    );
}
