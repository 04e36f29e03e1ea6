//! Untrusted inputs, fuzzed through the library's public parsers with proptest: no panic, and
//! either a result that keeps the parser's promises or a clear error.
//!
//! * Scenario files (`planner::scenario` + `planner::plan`): random JSON, and the public
//!   scenario files mutated byte by byte and value by value, parsed, validated and planned
//!   (with the run cut to a few hundred steps): a clear error, or a result whose path never
//!   passes `max_time_s` nor the speed limit.
//! * Store maps (`geometry::store_map`): random JSON and the demo store mutated, parsed and
//!   validated: a clear error naming the element, or a prepared map.
//! * Product CSV imports (`domain::import::parse_products`): random text, mutated valid
//!   files, and an export of the demo catalogue read back unchanged.
//! * Scanner codes (`domain::gtin::resolve`): random text and digit strings under the default
//!   and random (valid) label layouts, and every printable scale label read back.
//!
//! Case counts are modest (a few hundred per property) so the binary stays fast.

mod support;

use proptest::prelude::*;
use serde_json::Value;
use tillway::domain::demo;
use tillway::domain::gtin::{Embedded, Gtin, Item, LabelLayout, LabelLayouts, label_code, resolve};
use tillway::domain::import::{HEADER, parse_products};
use tillway::domain::product::{Pricing, Product};
use tillway::geometry::store_map::{StoreMap, demo_store};
use tillway::planner::scenario::Scenario;
use tillway::planner::{FieldKind, PlannerConfig, plan};

use support::scenarios;

/// Longest error message a scanner screen has to show (characters).
const SCREEN_CHARS: usize = 120;

// ---------------------------------------------------------------------------------------------
// Scenario files

/// Any JSON value, nested at most a few levels.
fn json_value() -> impl Strategy<Value = Value> {
    let leaf = prop_oneof![
        Just(Value::Null),
        any::<bool>().prop_map(Value::Bool),
        any::<i64>().prop_map(Value::from),
        any::<f64>()
            .prop_filter("JSON has no NaN or infinity", |f| f.is_finite())
            .prop_map(Value::from),
        prop_oneof![
            Just(1e300),
            Just(-1e300),
            Just(1e-300),
            Just(0.0),
            Just(-0.0)
        ]
        .prop_map(Value::from),
        ".{0,12}".prop_map(Value::String),
        prop_oneof![
            Just("circle"),
            Just("polygon"),
            Just("person"),
            Just("trolley")
        ]
        .prop_map(|s| Value::String(s.into())),
    ];
    leaf.prop_recursive(4, 48, 6, |inner| {
        prop_oneof![
            prop::collection::vec(inner.clone(), 0..6).prop_map(Value::Array),
            prop::collection::btree_map(scenario_key(), inner, 0..6)
                .prop_map(|m| Value::Object(m.into_iter().collect())),
        ]
    })
}

/// Object keys, mostly the format's own, so random objects get past the first field.
fn scenario_key() -> impl Strategy<Value = String> {
    prop_oneof![
        4 => prop::sample::select(vec![
            "name", "description", "bounds", "dt", "max_time_s", "trolley", "start", "radius",
            "max_speed", "goals", "at", "tolerance", "hold_while_occupied", "center",
            "static_obstacles", "dynamic_obstacles", "circle", "polygon", "velocity",
            "start_after_s", "stop_after_s", "kind",
        ])
        .prop_map(str::to_owned),
        1 => "[a-z_]{1,8}",
    ]
}

/// Replaces the value at a random place in `v` (chosen by `path`) with `new`.
fn replace_somewhere(v: &mut Value, path: &[usize], new: Value) {
    let Some((&step, rest)) = path.split_first() else {
        *v = new;
        return;
    };
    match v {
        Value::Array(a) if !a.is_empty() => {
            let i = step % a.len();
            replace_somewhere(&mut a[i], rest, new);
        }
        Value::Object(m) if !m.is_empty() => {
            let i = step % m.len();
            let child = m.values_mut().nth(i).expect("index below len");
            replace_somewhere(child, rest, new);
        }
        _ => *v = new,
    }
}

/// Most steps a fuzzed plan may take, so a case costs milliseconds (the planner's own limit is
/// a million).
const FUZZ_STEPS: f32 = 150.0;

/// Plans `sc` (cut to [`FUZZ_STEPS`] steps) with both fields and checks the result's promises.
fn check_plan(sc: &Scenario) {
    let mut sc = sc.clone();
    if sc.dt.is_finite()
        && sc.dt > 0.0
        && sc.max_time_s.is_finite()
        && sc.max_time_s > sc.dt * FUZZ_STEPS
    {
        sc.max_time_s = sc.dt * FUZZ_STEPS;
    }
    let cfg = PlannerConfig::default();
    for kind in [FieldKind::Improved, FieldKind::Classic] {
        match plan(&sc, &cfg, kind) {
            Err(e) => assert!(!e.to_string().trim().is_empty(), "{kind:?}: empty error"),
            Ok(r) => {
                let eps_t = sc.dt * 1e-3 + 1e-6;
                let first = r.path.first().expect("a path starts at the start");
                assert_eq!(first[0], 0.0, "the path starts at t = 0");
                assert_eq!(
                    [first[1], first[2]],
                    sc.trolley.start,
                    "the path starts at the start"
                );
                for row in &r.path {
                    assert!(
                        row.iter().all(|v| v.is_finite()),
                        "{kind:?}: non-finite row {row:?}"
                    );
                    assert!(
                        row[0] <= sc.max_time_s + eps_t,
                        "{kind:?}: t {} past max_time_s {}",
                        row[0],
                        sc.max_time_s
                    );
                }
                let limit = sc.trolley.max_speed * sc.dt;
                for w in r.path.windows(2) {
                    let step = ((w[1][1] - w[0][1]).powi(2) + (w[1][2] - w[0][2]).powi(2)).sqrt();
                    assert!(
                        step <= limit * (1.0 + 1e-3) + 1e-5,
                        "{kind:?}: step of {step} m > max_speed·dt = {limit} m at t {}",
                        w[1][0]
                    );
                }
                assert_eq!(
                    r.reached,
                    r.time_s.is_some(),
                    "{kind:?}: reached iff time_s"
                );
                if let Some(t) = r.time_s {
                    assert!(
                        t <= sc.max_time_s + eps_t,
                        "{kind:?}: reached at {t} past max_time_s"
                    );
                }
                assert!(r.path_length_m.is_finite() && r.path_length_m >= 0.0);
                assert!(!r.min_clearance_m.is_nan(), "{kind:?}: clearance is NaN");
            }
        }
    }
}

/// What a parsed scenario must allow without panicking: serialising it again, and planning.
fn check_scenario(sc: &Scenario) {
    check_plan(sc);
    let v = serde_json::to_value(sc).expect("a parsed scenario serialises");
    // A non-finite number (an f32 overflowed by `1e300`) serialises as `null`, which the format
    // refuses: the planner's validation must reject it before planning. Any other parsed
    // scenario reads back exactly as written.
    if !has_null(&v) {
        let back: Scenario = serde_json::from_value(v).expect("a finite scenario reads back");
        assert_eq!(&back, sc, "a scenario reads back as written");
    }
}

fn has_null(v: &Value) -> bool {
    match v {
        Value::Null => true,
        Value::Array(a) => a.iter().any(has_null),
        Value::Object(m) => m.values().any(has_null),
        _ => false,
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn random_json_is_a_scenario_or_an_error(v in json_value()) {
        let text = v.to_string();
        match serde_json::from_str::<Scenario>(&text) {
            Ok(sc) => check_scenario(&sc),
            Err(e) => prop_assert!(!e.to_string().is_empty()),
        }
    }

    #[test]
    fn random_bytes_are_a_scenario_or_an_error(bytes in prop::collection::vec(any::<u8>(), 0..256)) {
        if let Ok(sc) = serde_json::from_slice::<Scenario>(&bytes) {
            check_scenario(&sc);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn mutated_scenario_files_parse_or_fail_cleanly(
        file in any::<prop::sample::Index>(),
        edits in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>(), 0u8..3), 1..6),
    ) {
        let files = scenarios::files();
        prop_assume!(!files.is_empty());
        let (_, text) = &files[file.index(files.len())];
        let mut bytes = text.as_bytes().to_vec();
        for (at, byte, op) in edits {
            let i = at.index(bytes.len().max(1));
            match op {
                0 if i < bytes.len() => bytes[i] = byte,
                1 => bytes.insert(i.min(bytes.len()), byte),
                _ if i < bytes.len() => { bytes.remove(i); }
                _ => {}
            }
        }
        if let Ok(sc) = serde_json::from_slice::<Scenario>(&bytes) {
            check_scenario(&sc);
        }
    }

    #[test]
    fn scenario_files_with_a_value_replaced_parse_or_fail_cleanly(
        file in any::<prop::sample::Index>(),
        path in prop::collection::vec(any::<usize>(), 0..6),
        new in json_value(),
    ) {
        let files = scenarios::files();
        prop_assume!(!files.is_empty());
        let (name, text) = &files[file.index(files.len())];
        let mut v: Value = serde_json::from_str(text).expect("public scenario is JSON");
        replace_somewhere(&mut v, &path, new);
        match serde_json::from_value::<Scenario>(v) {
            Ok(sc) => check_scenario(&sc),
            Err(e) => prop_assert!(!e.to_string().is_empty(), "{name}: empty error"),
        }
    }
}

/// JSON pointers of every number in `v`.
fn number_pointers(v: &Value, at: String, out: &mut Vec<String>) {
    match v {
        Value::Number(_) => out.push(at),
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                number_pointers(x, format!("{at}/{i}"), out);
            }
        }
        Value::Object(m) => {
            for (k, x) in m {
                number_pointers(
                    x,
                    format!("{at}/{}", k.replace('~', "~0").replace('/', "~1")),
                    out,
                );
            }
        }
        _ => {}
    }
}

/// Numbers a scenario should survive: ordinary, zero, negative, tiny, huge.
fn tricky_number() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -100.0f64..100.0,
        1 => prop::sample::select(vec![0.0, -0.0, 1e-9, -1e-9, 1e-3, 1e6, -1e6, 1e30, -1e30, 1e300]),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    /// Numbers changed, structure kept: these get past the parser into validation and planning.
    #[test]
    fn scenario_files_with_numbers_changed_validate_and_plan_or_fail_cleanly(
        file in any::<prop::sample::Index>(),
        changes in prop::collection::vec((any::<prop::sample::Index>(), tricky_number()), 1..4),
    ) {
        let files = scenarios::files();
        prop_assume!(!files.is_empty());
        let (name, text) = &files[file.index(files.len())];
        let mut v: Value = serde_json::from_str(text).expect("public scenario is JSON");
        let mut pointers = Vec::new();
        number_pointers(&v, String::new(), &mut pointers);
        prop_assume!(!pointers.is_empty());
        for (at, x) in changes {
            let p = &pointers[at.index(pointers.len())];
            *v.pointer_mut(p).expect("pointer from the walk") = Value::from(x);
        }
        match serde_json::from_value::<Scenario>(v) {
            Ok(sc) => check_scenario(&sc),
            Err(e) => prop_assert!(!e.to_string().is_empty(), "{name}: empty error"),
        }
    }
}

#[test]
fn every_public_scenario_file_parses() {
    for (name, text) in scenarios::files() {
        let sc: Scenario = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{name}: {e}"));
        check_scenario(&sc);
    }
}

// ---------------------------------------------------------------------------------------------
// Store maps

/// Parses and validates a map document: a clear error or a prepared map, never a panic.
fn check_map(text: &[u8]) {
    let Ok(map) = serde_json::from_slice::<StoreMap>(text) else {
        return;
    };
    match map.validate() {
        Ok(_) => {}
        Err(e) => assert!(!e.to_string().trim().is_empty(), "empty map error"),
    }
}

#[test]
fn the_demo_store_map_is_valid() {
    let text = serde_json::to_vec(&demo_store()).expect("the demo map serialises");
    let map: StoreMap = serde_json::from_slice(&text).expect("the demo map reads back");
    assert!(map.validate().is_ok(), "the demo store is a valid map");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    #[test]
    fn random_json_is_a_map_or_an_error(v in json_value()) {
        check_map(v.to_string().as_bytes());
    }

    #[test]
    fn the_demo_map_with_a_value_replaced_validates_or_fails_cleanly(
        path in prop::collection::vec(any::<usize>(), 0..6),
        new in json_value(),
    ) {
        let mut v = serde_json::to_value(demo_store()).expect("the demo map serialises");
        replace_somewhere(&mut v, &path, new);
        check_map(v.to_string().as_bytes());
    }

    #[test]
    fn the_demo_map_mutated_bytewise_validates_or_fails_cleanly(
        edits in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>(), 0u8..3), 1..6),
    ) {
        let mut bytes = serde_json::to_vec(&demo_store()).expect("the demo map serialises");
        for (at, byte, op) in edits {
            let i = at.index(bytes.len());
            match op {
                0 => bytes[i] = byte,
                1 => bytes.insert(i, byte),
                _ => { bytes.remove(i); }
            }
        }
        check_map(&bytes);
    }
}

// ---------------------------------------------------------------------------------------------
// Product CSV imports

/// One CSV field, always quoted (`"` doubled inside).
fn quoted(s: &str) -> String {
    format!("\"{}\"", s.replace('"', "\"\""))
}

/// The CSV an export of `products` would be, in the import's format.
fn to_csv(products: &[Product], crlf: bool) -> String {
    let nl = if crlf { "\r\n" } else { "\n" };
    let mut out = HEADER.join(",") + nl;
    for p in products {
        let (unit, per_kg) = match p.pricing {
            Pricing::Unit(m) => (m.0.to_string(), String::new()),
            Pricing::PerKg(m) => (String::new(), m.0.to_string()),
        };
        let row = [
            p.gtin.as_str().to_owned(),
            quoted(&p.name),
            unit,
            per_kg,
            p.vat_rate.bp().to_string(),
            p.min_age.map(|a| a.to_string()).unwrap_or_default(),
            p.active.to_string(),
        ];
        out += &row.join(",");
        out += nl;
    }
    out
}

/// Checks what `parse_products` promises about `text`, whatever it is.
fn check_import(text: &str) -> Result<usize, TestCaseError> {
    // Records can span lines inside quotes, but never more records than physical lines.
    let lines = text.split('\n').count().max(1);
    match parse_products(text) {
        Ok(products) => {
            prop_assert!(
                products.len() < lines,
                "{} products from {lines} lines",
                products.len()
            );
            let mut gtins: Vec<Gtin> = products.iter().map(|p| p.gtin).collect();
            gtins.sort();
            gtins.dedup();
            prop_assert_eq!(gtins.len(), products.len(), "GTINs are unique");
            Ok(products.len())
        }
        Err(errors) => {
            prop_assert!(!errors.is_empty(), "an Err names at least one row");
            for w in errors.windows(2) {
                prop_assert!(w[0].line <= w[1].line, "errors in line order: {:?}", errors);
            }
            for e in &errors {
                prop_assert!(
                    e.line >= 1 && e.line <= lines + 1,
                    "line {} of {lines}",
                    e.line
                );
                prop_assert!(!e.reason.trim().is_empty(), "line {}: empty reason", e.line);
                prop_assert!(
                    e.reason.chars().count() <= 300,
                    "line {}: reason too long",
                    e.line
                );
            }
            Ok(0)
        }
    }
}

/// CSV-ish text: the header or garbage, then rows of plausible and implausible fields.
fn csvish() -> impl Strategy<Value = String> {
    let field = prop_oneof![
        Just(String::new()),
        "[0-9]{1,15}",
        "-?[0-9]{1,20}",
        "[ a-zA-Z,\"\\r\\n]{0,12}",
        ".{0,10}",
        prop::sample::select(vec!["true", "false", "yes", "0", "1", "maybe"])
            .prop_map(str::to_owned),
        prop::sample::select(demo::catalogue()).prop_map(|p| p.gtin.as_str().to_owned()),
    ];
    let row = prop::collection::vec(field, 0..9).prop_map(|f| f.join(","));
    let header = prop_oneof![
        4 => Just(HEADER.join(",")),
        1 => "[a-z_,]{0,40}",
    ];
    let nl = prop_oneof![Just("\n"), Just("\r\n"), Just("\r")];
    (header, prop::collection::vec(row, 0..12), nl, any::<bool>()).prop_map(|(h, rows, nl, bom)| {
        let body = std::iter::once(h).chain(rows).collect::<Vec<_>>().join(nl);
        if bom { format!("\u{feff}{body}") } else { body }
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn random_text_imports_or_reports_rows(text in ".{0,200}") {
        check_import(&text)?;
    }

    #[test]
    fn csvish_text_imports_or_reports_rows(text in csvish()) {
        check_import(&text)?;
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    #[test]
    fn an_exported_catalogue_reads_back_unchanged(
        picks in prop::sample::subsequence(demo::catalogue(), 0..40),
        crlf in any::<bool>(),
    ) {
        let csv = to_csv(&picks, crlf);
        let back = parse_products(&csv);
        prop_assert_eq!(back, Ok(picks));
    }

    #[test]
    fn mutated_valid_files_import_or_report_rows(
        picks in prop::sample::subsequence(demo::catalogue(), 1..20),
        edits in prop::collection::vec((any::<prop::sample::Index>(), any::<char>(), 0u8..3), 1..5),
    ) {
        let mut chars: Vec<char> = to_csv(&picks, false).chars().collect();
        for (at, c, op) in edits {
            let i = at.index(chars.len().max(1));
            match op {
                0 if i < chars.len() => chars[i] = c,
                1 => chars.insert(i.min(chars.len()), c),
                _ if i < chars.len() => { chars.remove(i); }
                _ => {}
            }
        }
        let text: String = chars.into_iter().collect();
        check_import(&text)?;
    }
}

// ---------------------------------------------------------------------------------------------
// Scanner codes

/// A label layout, valid or not (the constructor must sort them out).
fn any_layout() -> impl Strategy<Value = LabelLayout> {
    (
        prop_oneof![
            4 => prop::sample::select(vec!["02", "20", "21", "22", "23", "24", "25", "26", "27", "28", "29"]).prop_map(str::to_owned),
            1 => "[0-9a]{0,3}",
        ],
        prop_oneof![Just(Embedded::Price), Just(Embedded::Weight)],
        0u8..12,
        0u8..12,
        any::<bool>(),
    )
        .prop_map(|(prefix, embedded, item_digits, value_digits, price_check_digit)| LabelLayout {
            prefix,
            embedded,
            item_digits,
            value_digits,
            price_check_digit,
        })
}

/// Valid label layouts: the default, none, or whatever random set the constructor accepts.
fn layouts() -> impl Strategy<Value = LabelLayouts> {
    prop_oneof![
        2 => Just(LabelLayouts::default()),
        1 => Just(LabelLayouts::none()),
        2 => prop::collection::vec(any_layout(), 0..5)
            .prop_map(|v| LabelLayouts::new(v).unwrap_or_default()),
    ]
}

/// What a scanner may send: digits of every length around the legal ones, digits with
/// noise, restricted-circulation and refused prefixes, anything at all.
fn scanned() -> impl Strategy<Value = String> {
    prop_oneof![
        3 => "[0-9]{0,16}",
        2 => "(02|2[0-9]|04|05|99|98[0-4]|97[7-9])[0-9]{6,12}",
        1 => "[0-9]{8}|[0-9]{12,14}",
        1 => " {0,2}[0-9 -]{0,16} {0,2}",
        1 => ".{0,20}",
        1 => prop::sample::select(demo::catalogue()).prop_map(|p| p.gtin.short_form().to_owned()),
    ]
}

/// Checks what `resolve` promises about `raw` under `layouts`.
fn check_code(raw: &str, layouts: &LabelLayouts) -> Result<(), TestCaseError> {
    match resolve(raw, layouts) {
        Ok(r) => {
            for g in [r.code, r.item.gtin()] {
                prop_assert_eq!(g.as_str().len(), 14);
                prop_assert!(g.as_str().bytes().all(|b| b.is_ascii_digit()));
                prop_assert_eq!(g.as_str().parse::<Gtin>(), Ok(g), "a valid GTIN-14");
            }
            // The normalised code reads back as the same item.
            let again = resolve(r.code.as_str(), layouts);
            prop_assert_eq!(
                again.map(|a| a.item),
                Ok(r.item),
                "{} re-read",
                r.code.as_str()
            );
            if let Item::PriceEmbedded { price_minor, .. } = r.item {
                prop_assert!(price_minor.0 >= 0, "a label price is never negative");
            }
        }
        Err(e) => {
            let msg = e.to_string();
            prop_assert!(!msg.trim().is_empty());
            prop_assert!(
                msg.chars().count() <= SCREEN_CHARS,
                "too long for a screen: {msg}"
            );
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn any_scanned_code_resolves_or_is_refused_clearly(raw in scanned(), layouts in layouts()) {
        check_code(&raw, &layouts)?;
    }

    #[test]
    fn random_layout_sets_never_break_the_constructor(v in prop::collection::vec(any_layout(), 0..6)) {
        if let Ok(l) = LabelLayouts::new(v) {
            let json = serde_json::to_string(&l).expect("layouts serialise");
            let back: LabelLayouts = serde_json::from_str(&json).expect("valid layouts read back");
            prop_assert_eq!(back, l);
        }
    }

    #[test]
    fn every_printable_scale_label_reads_back(
        layout in any_layout(),
        item in 0u32..200_000,
        value in 0u32..2_000_000,
    ) {
        // label_code takes unvalidated layouts too: it must answer None, never panic.
        let Some(label) = label_code(&layout, item, value) else { return Ok(()) };
        let Ok(layouts) = LabelLayouts::new(vec![layout.clone()]) else {
            // An invalid layout that still printed: at least it must be a valid GTIN.
            prop_assert_eq!(label.as_str().parse::<Gtin>(), Ok(label));
            return Ok(());
        };
        let r = resolve(label.short_form(), &layouts);
        let r = match r {
            Ok(r) => r,
            Err(e) => return Err(TestCaseError::fail(format!("{} refused: {e}", label.short_form()))),
        };
        match (layout.embedded, r.item) {
            (Embedded::Price, Item::PriceEmbedded { price_minor, .. }) => {
                prop_assert_eq!(price_minor.0, i64::from(value));
            }
            (Embedded::Weight, Item::WeightEmbedded { weight_g, .. }) => {
                prop_assert_eq!(weight_g, value);
            }
            (_, other) => return Err(TestCaseError::fail(format!("read as {other:?}"))),
        }
        check_code(label.short_form(), &layouts)?;
    }
}
