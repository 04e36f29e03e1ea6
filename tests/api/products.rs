//! The catalogue: create, replace, read, delete, search with pages, CSV import.

use serde_json::{Value, json};
use tillway::domain::gtin::Gtin;

use crate::support::{Engine, TestApp, on_both};

on_both!(
    put_get_delete_product,
    product_validation_is_422,
    only_admin_writes_products,
    search_pages_through_names,
    import_is_all_or_nothing,
    issue_6_control_characters_in_a_search_are_400,
);

/// A valid GTIN-13 from a 12-digit body number.
pub fn gtin13(n: u64) -> String {
    let body = format!("{n:012}");
    let digits: Vec<u8> = body.bytes().map(|b| b - b'0').collect();
    let mut padded = vec![0u8];
    padded.extend(digits);
    Gtin::with_check_digit(&padded)
        .unwrap()
        .short_form()
        .to_owned()
}

pub fn product(gtin: &str, name: &str, price: i64) -> Value {
    json!({"gtin": gtin, "name": name, "unit_price_minor": price, "vat_rate_bp": 700, "active": true})
}

async fn put_get_delete_product(app: TestApp) {
    let admin = app.admin();
    let body = product("4006381333931", "Still water 1.5 l", 49);
    let r = app
        .call(
            "PUT",
            "/api/v1/products/4006381333931",
            Some(&admin),
            Some(body.clone()),
        )
        .await;
    assert_eq!(r.status, 201, "{}", r.text);
    assert_eq!(r.body["gtin"], "04006381333931");
    let mut changed = body.clone();
    changed["unit_price_minor"] = json!(59);
    changed["min_age"] = json!(18);
    let r = app
        .call(
            "PUT",
            "/api/v1/products/04006381333931",
            Some(&admin),
            Some(changed),
        )
        .await;
    assert_eq!(r.status, 200, "{}", r.text);
    let scanner = app.scanner(4);
    let r = app.get("/api/v1/products/4006381333931", &scanner).await;
    assert_eq!(r.status, 200);
    assert_eq!(r.body["unit_price_minor"], 59);
    assert_eq!(r.body["min_age"], 18);
    let r = app
        .call(
            "DELETE",
            "/api/v1/products/4006381333931",
            Some(&admin),
            None,
        )
        .await;
    assert_eq!(r.status, 204);
    assert_eq!(
        app.get("/api/v1/products/4006381333931", &scanner)
            .await
            .status,
        404
    );
    let r = app
        .call(
            "DELETE",
            "/api/v1/products/4006381333931",
            Some(&admin),
            None,
        )
        .await;
    assert_eq!(r.status, 404);
}

async fn product_validation_is_422(app: TestApp) {
    let admin = app.admin();
    let path = "/api/v1/products/4006381333931";
    let cases = [
        product("4006381333932", "Bad check", 1),
        product("96385074", "Other gtin than the path", 1),
        json!({"gtin": "4006381333931", "name": "Both", "unit_price_minor": 1, "price_per_kg_minor": 2, "vat_rate_bp": 700}),
        json!({"gtin": "4006381333931", "name": "None", "vat_rate_bp": 700}),
        json!({"gtin": "4006381333931", "name": "", "unit_price_minor": 1, "vat_rate_bp": 700}),
        json!({"gtin": "4006381333931", "name": "Neg", "unit_price_minor": -1, "vat_rate_bp": 700}),
        json!({"gtin": "4006381333931", "name": "Vat", "unit_price_minor": 1, "vat_rate_bp": 20000}),
        json!({"gtin": "4006381333931", "name": "Type", "unit_price_minor": "1", "vat_rate_bp": 700}),
        json!({"gtin": "4006381333931", "name": "Extra", "unit_price_minor": 1, "vat_rate_bp": 700, "colour": "red"}),
        json!([1, 2, 3]),
    ];
    for body in cases {
        let r = app
            .call("PUT", path, Some(&admin), Some(body.clone()))
            .await;
        assert_eq!(r.status, 422, "{body} → {}", r.text);
    }
    let r = app
        .call(
            "PUT",
            "/api/v1/products/12ab",
            Some(&admin),
            Some(product("4006381333931", "x", 1)),
        )
        .await;
    assert_eq!(r.status, 422);
    let r = app.get("/api/v1/products/4006381333931", &admin).await;
    assert_eq!(r.status, 404, "nothing was half-written");
    let r = app.get("/api/v1/products/not-a-gtin", &admin).await;
    assert_eq!(r.status, 422);
}

async fn only_admin_writes_products(app: TestApp) {
    for token in [app.cashier(), app.scanner(1)] {
        let r = app
            .call(
                "PUT",
                "/api/v1/products/4006381333931",
                Some(&token),
                Some(product("4006381333931", "x", 1)),
            )
            .await;
        assert_eq!(r.status, 403);
        let r = app
            .call_raw(
                "POST",
                "/api/v1/products/import",
                Some(&token),
                "text/csv",
                b"gtin\n".to_vec(),
            )
            .await;
        assert_eq!(r.status, 403);
    }
}

async fn search_pages_through_names(app: TestApp) {
    let admin = app.admin();
    for i in 0..7u64 {
        let g = gtin13(7_100_000_000 + i);
        let name = if i % 2 == 0 {
            format!("Zyxapple juice {i}")
        } else {
            format!("Zyxpear 100% {i}")
        };
        let r = app
            .call(
                "PUT",
                &format!("/api/v1/products/{g}"),
                Some(&admin),
                Some(product(&g, &name, 100)),
            )
            .await;
        assert!(r.status == 201 || r.status == 200, "{}", r.text);
    }
    let scanner = app.scanner(1);
    let mut seen = Vec::new();
    let mut cursor = String::new();
    loop {
        let r = app
            .get(
                &format!("/api/v1/products?q=ZYXAPPLE%20JUICE&limit=2&cursor={cursor}"),
                &scanner,
            )
            .await;
        assert_eq!(r.status, 200, "{}", r.text);
        for p in r.body["items"].as_array().unwrap() {
            seen.push(p["name"].as_str().unwrap().to_owned());
        }
        match r.body["next_cursor"].as_str() {
            Some(c) => cursor = c.to_owned(),
            None => break,
        }
    }
    assert_eq!(seen.len(), 4, "{seen:?}");
    assert!(seen.iter().all(|n| n.starts_with("Zyxapple juice")));
    let r = app
        .get("/api/v1/products?q=zyxpear%20100%25", &scanner)
        .await;
    assert_eq!(
        r.body["items"].as_array().unwrap().len(),
        3,
        "a literal % matches only itself"
    );
    for bad in ["limit=0", "limit=501", "limit=x", "cursor=abc"] {
        let r = app.get(&format!("/api/v1/products?{bad}"), &scanner).await;
        assert_eq!(r.status, 400, "{bad}");
    }
}

fn csv(rows: &[String]) -> Vec<u8> {
    let mut s =
        String::from("gtin,name,unit_price_minor,price_per_kg_minor,vat_rate_bp,min_age,active\n");
    for r in rows {
        s.push_str(r);
        s.push('\n');
    }
    s.into_bytes()
}

async fn import_is_all_or_nothing(app: TestApp) {
    let admin = app.admin();
    let good1 = gtin13(8_100_000_001);
    let good2 = gtin13(8_100_000_002);
    let bad = csv(&[
        format!("{good1},\"Water, still\",49,,700,,true"),
        "4006381333932,Bad check,1,,700,,true".into(),
        format!("{good2},No price,,,700,,true"),
    ]);
    let r = app
        .call_raw(
            "POST",
            "/api/v1/products/import",
            Some(&admin),
            "text/csv",
            bad,
        )
        .await;
    assert_eq!(r.status, 422, "{}", r.text);
    let lines: Vec<i64> = r.body["errors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["line"].as_i64().unwrap())
        .collect();
    assert_eq!(lines, vec![3, 4]);
    assert_eq!(
        app.get(&format!("/api/v1/products/{good1}"), &admin)
            .await
            .status,
        404
    );
    let good = csv(&[
        format!("{good1},\"Water, still\",49,,700,,true"),
        format!("{good2},Bananas loose,,199,700,,true"),
    ]);
    let r = app
        .call_raw(
            "POST",
            "/api/v1/products/import",
            Some(&admin),
            "text/csv; charset=utf-8",
            good,
        )
        .await;
    assert_eq!(r.status, 200, "{}", r.text);
    assert_eq!(r.body["imported"], 2);
    let r = app.get(&format!("/api/v1/products/{good2}"), &admin).await;
    assert_eq!(r.body["price_per_kg_minor"], 199);
    let r = app
        .call_raw(
            "POST",
            "/api/v1/products/import",
            Some(&admin),
            "application/json",
            b"{}".to_vec(),
        )
        .await;
    assert_eq!(r.status, 415);
    let r = app
        .call_raw(
            "POST",
            "/api/v1/products/import",
            Some(&admin),
            "text/csv",
            vec![0xff, 0xfe],
        )
        .await;
    assert_eq!(r.status, 400);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn import_takes_100k_rows() {
    // A debug build on a busy machine is slow: allow it minutes, not the usual seconds.
    let app = TestApp::spawn_with(Engine::Sqlite, &[("TILLWAY_REQUEST_TIMEOUT_MS", "300000")])
        .await
        .unwrap();
    let rows: Vec<String> = (0..100_000u64)
        .map(|i| {
            format!(
                "{},Product number {i},{},,2000,,true",
                gtin13(5_000_000_000 + i),
                100 + i % 900
            )
        })
        .collect();
    let body = csv(&rows);
    assert!(body.len() > 64 * 1024 * 50);
    let res = app
        .http
        .post(app.url("/api/v1/products/import"))
        .bearer_auth(app.admin())
        .header("content-type", "text/csv")
        .timeout(std::time::Duration::from_secs(300))
        .body(body)
        .send()
        .await
        .expect("import request");
    let r = app.finish("POST", "/api/v1/products/import", res).await;
    assert_eq!(r.status, 200, "{}", r.text);
    assert_eq!(r.body["imported"], 100_000);
    let last = gtin13(5_000_099_999);
    let r = app
        .get(&format!("/api/v1/codes/{last}"), &app.scanner(1))
        .await;
    assert_eq!(r.status, 200);
}

/// `tillway import FILE` writes every row, or none with every bad line reported.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_import_subcommand_is_all_or_nothing() {
    let db = crate::support::TestDb::fresh(Engine::Sqlite).await.unwrap();
    let file = db.data_dir.path().join("products.csv");
    let g = gtin13(9_100_000_001);
    std::fs::write(
        &file,
        csv(&[
            format!("{g},Imported tea,250,,700,,true"),
            "123,bad,1,,700,,true".into(),
        ]),
    )
    .unwrap();
    let run = |file: &std::path::Path| {
        std::process::Command::new(env!("CARGO_BIN_EXE_tillway"))
            .arg("import")
            .arg(file)
            .env("DATABASE_URL", &db.url)
            .env("RUST_LOG", "warn")
            .output()
            .unwrap()
    };
    let out = run(&file);
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains(":3:"),
        "{out:?}"
    );
    std::fs::write(&file, csv(&[format!("{g},Imported tea,250,,700,,true")])).unwrap();
    let out = run(&file);
    assert!(out.status.success(), "{out:?}");
    let app = TestApp::start_on(db, &[]).await;
    let r = app
        .get(&format!("/api/v1/products/{g}"), &app.admin())
        .await;
    assert_eq!(r.status, 200);
    assert_eq!(r.body["name"], "Imported tea");
}

/// Found by schemathesis: PostgreSQL refuses a NUL in text, which used to surface as a 500.
async fn issue_6_control_characters_in_a_search_are_400(app: TestApp) {
    let r = app.get("/api/v1/products?q=a%00b", &app.admin()).await;
    assert_eq!(r.status, 400, "{}", r.text);
    assert_eq!(r.content_type, "application/problem+json");
}
