//! Tests of the drawings: well-formed XML, what must appear, determinism, size, and the
//! public scenarios rendered to `/tmp/tillway-svg/` for a human to look at.

use super::*;
use crate::planner::scenario::{Goal, HoldZone, MovingShape, ObstacleKind, TrolleySpec};

// ---------------------------------------------------------------- a tiny XML checker

/// One element: its name and attributes.
#[derive(Debug)]
struct El {
    name: String,
    attrs: Vec<(String, String)>,
    /// Text directly inside (unescaped), for `<text>` and `<title>`.
    text: String,
}

impl El {
    fn attr(&self, k: &str) -> Option<&str> {
        self.attrs
            .iter()
            .find(|(n, _)| n == k)
            .map(|(_, v)| v.as_str())
    }
    fn num(&self, k: &str) -> f64 {
        self.attr(k)
            .unwrap_or_else(|| panic!("{} has no {k}", self.name))
            .parse()
            .unwrap()
    }
    fn has_class(&self, c: &str) -> bool {
        self.attr("class")
            .is_some_and(|v| v.split(' ').any(|x| x == c))
    }
}

/// Checks well-formedness (XML 1.0, without DTDs): one root, properly nested and matching
/// tags, quoted unique attributes, no `<` in attribute values, only the five predefined or
/// numeric entities. Returns the elements in document order.
fn parse(s: &str) -> Result<Vec<El>, String> {
    let b = s.as_bytes();
    let mut i = 0;
    let mut stack: Vec<usize> = Vec::new();
    let mut els: Vec<El> = Vec::new();
    let mut roots = 0;
    let is_name = |c: u8, first: bool| {
        c.is_ascii_alphabetic()
            || c == b'_'
            || c == b':'
            || (!first && (c.is_ascii_digit() || c == b'-' || c == b'.'))
    };
    let unescape = |t: &str| -> Result<String, String> {
        let mut out = String::new();
        let mut rest = t;
        while let Some(k) = rest.find('&') {
            out.push_str(&rest[..k]);
            let end = rest[k..]
                .find(';')
                .ok_or_else(|| format!("bare & in {t:?}"))?
                + k;
            let ent = &rest[k + 1..end];
            let c = match ent {
                "amp" => '&',
                "lt" => '<',
                "gt" => '>',
                "quot" => '"',
                "apos" => '\'',
                _ if ent.starts_with("#x") => u32::from_str_radix(&ent[2..], 16)
                    .ok()
                    .and_then(char::from_u32)
                    .ok_or_else(|| format!("bad entity &{ent};"))?,
                _ if ent.starts_with('#') => ent[1..]
                    .parse::<u32>()
                    .ok()
                    .and_then(char::from_u32)
                    .ok_or_else(|| format!("bad entity &{ent};"))?,
                _ => return Err(format!("unknown entity &{ent};")),
            };
            out.push(c);
            rest = &rest[end + 1..];
        }
        out.push_str(rest);
        if out
            .chars()
            .any(|c| (c as u32) < 0x20 && !matches!(c, '\t' | '\n' | '\r'))
        {
            return Err("control character".into());
        }
        Ok(out)
    };
    while i < b.len() {
        if b[i] != b'<' {
            let end = s[i..].find('<').map_or(b.len(), |k| i + k);
            let text = unescape(&s[i..end])?;
            match stack.last() {
                Some(&top) => els[top].text.push_str(&text),
                None if !text.trim().is_empty() => {
                    return Err(format!("text outside root: {text:?}"));
                }
                None => {}
            }
            i = end;
            continue;
        }
        if s[i..].starts_with("<!--") {
            let end = s[i + 4..].find("-->").ok_or("open comment")? + i + 4;
            if s[i + 4..end].contains("--") {
                return Err("-- in comment".into());
            }
            i = end + 3;
        } else if s[i..].starts_with("<?") {
            i = s[i..].find("?>").ok_or("open PI")? + i + 2;
        } else if s[i..].starts_with("</") {
            let end = s[i..].find('>').ok_or("open end tag")? + i;
            let name = s[i + 2..end].trim();
            let top = stack.pop().ok_or_else(|| format!("stray </{name}>"))?;
            if els[top].name != name {
                return Err(format!("</{name}> closes <{}>", els[top].name));
            }
            i = end + 1;
        } else {
            i += 1;
            let n0 = i;
            if i >= b.len() || !is_name(b[i], true) {
                return Err(format!("bad tag at {i}"));
            }
            while i < b.len() && is_name(b[i], false) {
                i += 1;
            }
            let name = s[n0..i].to_string();
            let mut attrs: Vec<(String, String)> = Vec::new();
            loop {
                let ws = i;
                while i < b.len() && b[i].is_ascii_whitespace() {
                    i += 1;
                }
                if i >= b.len() {
                    return Err("unterminated tag".into());
                }
                if s[i..].starts_with("/>") || b[i] == b'>' {
                    let empty = b[i] == b'/';
                    i += if empty { 2 } else { 1 };
                    if stack.is_empty() {
                        roots += 1;
                    }
                    els.push(El {
                        name,
                        attrs,
                        text: String::new(),
                    });
                    if !empty {
                        stack.push(els.len() - 1);
                    }
                    break;
                }
                if ws == i {
                    return Err(format!("no space before attribute in <{name}>"));
                }
                let a0 = i;
                if !is_name(b[i], true) {
                    return Err(format!("bad attribute in <{name}> at {i}"));
                }
                while i < b.len() && is_name(b[i], false) {
                    i += 1;
                }
                let an = s[a0..i].to_string();
                if b.get(i) != Some(&b'=') {
                    return Err(format!("attribute {an} without ="));
                }
                i += 1;
                let q = *b.get(i).ok_or("eof")?;
                if q != b'"' && q != b'\'' {
                    return Err(format!("unquoted attribute {an}"));
                }
                let end = s[i + 1..].find(q as char).ok_or("open attribute")? + i + 1;
                let raw = &s[i + 1..end];
                if raw.contains('<') {
                    return Err(format!("< in attribute {an}"));
                }
                if attrs.iter().any(|(n, _)| *n == an) {
                    return Err(format!("duplicate attribute {an} in <{name}>"));
                }
                attrs.push((an, unescape(raw)?));
                i = end + 1;
            }
        }
    }
    if let Some(&top) = stack.last() {
        return Err(format!("<{}> never closed", els[top].name));
    }
    if roots != 1 {
        return Err(format!("{roots} root elements"));
    }
    Ok(els)
}

#[test]
fn the_checker_rejects_broken_xml() {
    assert!(parse("<a><b/></a>").is_ok());
    assert!(parse(r#"<a x="1" y='2'>t &amp; &#60;</a>"#).is_ok());
    for bad in [
        "<a><b></a>",
        "<a>",
        "<a/><b/>",
        "<a x=1/>",
        r#"<a x="1" x="2"/>"#,
        "<a>&nope;</a>",
        "<a>x & y</a>",
        r#"<a x="<"/>"#,
        "text<a/>",
        "<a>\u{1}</a>",
    ] {
        assert!(parse(bad).is_err(), "accepted {bad:?}");
    }
}

// ---------------------------------------------------------------- fixtures

fn public_scenarios() -> Vec<Scenario> {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/scenarios");
    let entries = std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{dir}: {e}"));
    let mut paths: Vec<_> = entries
        .map(|e| e.unwrap().path())
        .filter(|p| {
            p.extension().is_some_and(|x| x == "json")
                && p.file_name().is_some_and(|n| n != "expected.json")
        })
        .collect();
    paths.sort();
    paths
        .iter()
        .map(|p| serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap())
        .collect()
}

fn small() -> Scenario {
    Scenario {
        name: "small".into(),
        description: "one circle, one square, a person".into(),
        bounds: [[0.0, 0.0], [10.0, 10.0]],
        dt: 0.25,
        max_time_s: 60.0,
        trolley: TrolleySpec {
            start: [1.0, 1.0],
            radius: 0.25,
            max_speed: 1.2,
            max_accel: None,
            clearance: None,
        },
        goals: vec![Goal {
            at: [8.0, 9.0],
            tolerance: 0.2,
            hold_while_occupied: Some(HoldZone {
                center: [8.0, 9.0],
                radius: 2.0,
            }),
        }],
        static_obstacles: vec![
            Shape::Circle {
                center: [5.0, 6.0],
                radius: 0.5,
            },
            Shape::Polygon(vec![[2.0, 5.0], [3.0, 5.0], [3.0, 7.0], [2.0, 7.0]]),
        ],
        dynamic_obstacles: vec![MovingShape {
            shape: Shape::Circle {
                center: [6.0, 0.5],
                radius: 0.3,
            },
            velocity: [0.0, 0.8],
            start_after_s: 1.0,
            stop_after_s: Some(8.0),
            kind: ObstacleKind::Person,
        }],
    }
}

/// Signed distance from `p` to a shape's surface (negative inside).
fn distance(p: [f64; 2], s: &Shape) -> f64 {
    match s {
        Shape::Circle { center, radius } => {
            (p[0] - f64::from(center[0])).hypot(p[1] - f64::from(center[1])) - f64::from(*radius)
        }
        Shape::Polygon(v) => {
            let v: Vec<[f64; 2]> = v.iter().map(|q| q.map(f64::from)).collect();
            let mut inside = false;
            let mut d = f64::INFINITY;
            for k in 0..v.len() {
                let (a, b) = (v[k], v[(k + 1) % v.len()]);
                if (a[1] > p[1]) != (b[1] > p[1])
                    && p[0] < a[0] + (p[1] - a[1]) / (b[1] - a[1]) * (b[0] - a[0])
                {
                    inside = !inside;
                }
                let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
                let l2 = dx * dx + dy * dy;
                let t = if l2 > 0.0 {
                    (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / l2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                d = d.min((p[0] - a[0] - t * dx).hypot(p[1] - a[1] - t * dy));
            }
            if inside { -d } else { d }
        }
    }
}

/// An analytic stand-in for the planner's field: a quadratic bowl around the last goal plus a
/// Khatib-style `(1/d − 1/d₀)²` term per static obstacle; `None` inside obstacles.
fn test_potential(sc: &Scenario, p: [f64; 2]) -> Option<f64> {
    const D0: f64 = 2.0;
    let g = sc.goals.last().map_or([0.0, 0.0], |g| g.at.map(f64::from));
    let mut u = 0.5 * ((p[0] - g[0]).powi(2) + (p[1] - g[1]).powi(2));
    for s in &sc.static_obstacles {
        let d = distance(p, s);
        if d <= 0.0 {
            return None;
        }
        if d < D0 {
            u += 2.0 * (1.0 / d - 1.0 / D0).powi(2);
        }
    }
    Some(u)
}

fn test_field(sc: &Scenario) -> impl Fn(Point2<Real>) -> Option<FieldSample> + '_ {
    move |p: Point2<Real>| {
        let p = [f64::from(p.x), f64::from(p.y)];
        let u = test_potential(sc, p)?;
        const H: f64 = 1e-3;
        let du = |dx: f64, dy: f64| test_potential(sc, [p[0] + dx, p[1] + dy]);
        let gx = (du(H, 0.0)? - du(-H, 0.0)?) / (2.0 * H);
        let gy = (du(0.0, H)? - du(0.0, -H)?) / (2.0 * H);
        Some(FieldSample {
            potential: u as Real,
            force: [-gx as Real, -gy as Real],
        })
    }
}

/// A stand-in path (the planner lives on another branch): steps of `max_speed·dt` down the
/// test field, toward each goal in turn, waiting while a hold zone is occupied.
fn test_result(sc: &Scenario) -> PlanResult {
    let mut p = sc.trolley.start.map(f64::from);
    let step = f64::from(sc.trolley.max_speed * sc.dt);
    let dt = f64::from(sc.dt);
    let mut path = vec![[0.0, p[0] as Real, p[1] as Real]];
    let mut t = 0.0;
    let mut length = 0.0;
    let mut reached = false;
    'goals: for (k, g) in sc.goals.iter().enumerate() {
        let goal = g.at.map(f64::from);
        while t < f64::from(sc.max_time_s) {
            let occupied = g.hold_while_occupied.as_ref().is_some_and(|h| {
                sc.dynamic_obstacles.iter().any(|m| {
                    let o = motion::offset(m, t);
                    let c = motion::centroid(&m.shape);
                    m.kind == ObstacleKind::Trolley
                        && (c[0] + o[0] - f64::from(h.center[0]))
                            .hypot(c[1] + o[1] - f64::from(h.center[1]))
                            < f64::from(h.radius)
                })
            });
            let to = [goal[0] - p[0], goal[1] - p[1]];
            let dist = to[0].hypot(to[1]);
            if dist <= f64::from(g.tolerance) {
                if k + 1 == sc.goals.len() {
                    reached = true;
                    break 'goals;
                }
                break;
            }
            t += dt;
            if !occupied {
                // Head for the goal, pushed off static obstacles by the test field's repulsion.
                let mut dir = [to[0] / dist, to[1] / dist];
                for s in &sc.static_obstacles {
                    let d = distance(p, s).max(0.05);
                    if d < 1.2 {
                        let e = 1e-3;
                        let nx = (distance([p[0] + e, p[1]], s) - distance([p[0] - e, p[1]], s))
                            / (2.0 * e);
                        let ny = (distance([p[0], p[1] + e], s) - distance([p[0], p[1] - e], s))
                            / (2.0 * e);
                        let w = (1.2 - d) / d;
                        // Repel, and slide sideways (left of the goal direction) to get round.
                        dir[0] += w * (nx - ny * 0.8);
                        dir[1] += w * (ny + nx * 0.8);
                    }
                }
                let n = dir[0].hypot(dir[1]).max(1e-9);
                let s = step.min(dist);
                let r = f64::from(sc.trolley.radius);
                let q = [
                    (p[0] + dir[0] / n * s).clamp(
                        f64::from(sc.bounds[0][0]) + r,
                        f64::from(sc.bounds[1][0]) - r,
                    ),
                    (p[1] + dir[1] / n * s).clamp(
                        f64::from(sc.bounds[0][1]) + r,
                        f64::from(sc.bounds[1][1]) - r,
                    ),
                ];
                length += s;
                p = q;
            }
            path.push([t as Real, p[0] as Real, p[1] as Real]);
        }
    }
    PlanResult {
        scenario: sc.name.clone(),
        reached,
        time_s: reached.then_some(t as Real),
        path,
        path_length_m: length as Real,
        min_clearance_m: 0.31,
        local_minimum_escapes: 0,
        compute_ms: 0.0,
    }
}

fn render_full(sc: &Scenario) -> String {
    let field = test_field(sc);
    let r = test_result(sc);
    scenario_svg(sc, Some(&r), Some(&field))
}

// ---------------------------------------------------------------- what must hold

#[test]
fn every_public_scenario_draws_well_formed_with_and_without_layers() {
    for sc in public_scenarios() {
        for (r, f) in [(false, false), (true, false), (false, true), (true, true)] {
            let field = test_field(&sc);
            let result = test_result(&sc);
            let svg = scenario_svg(
                &sc,
                r.then_some(&result),
                f.then_some(&field as &dyn Fn(Point2<Real>) -> Option<FieldSample>),
            );
            let els = parse(&svg).unwrap_or_else(|e| panic!("{} (r {r}, f {f}): {e}", sc.name));
            assert_eq!(els[0].name, "svg");
            assert_eq!(els[0].attr("xmlns"), Some("http://www.w3.org/2000/svg"));
        }
    }
}

#[test]
fn every_static_obstacle_appears_where_it_is() {
    let sc = small();
    let els = parse(&scenario_svg(&sc, None, None)).unwrap();
    let shelves: Vec<&El> = els.iter().filter(|e| e.has_class("shelf")).collect();
    assert_eq!(shelves.len(), sc.static_obstacles.len());
    // 10 × 10 m into 800 × 600 px → 60 px/m; floor's top-left at (LEFT, TOP).
    let f = fit(sc.bounds, &SvgOptions::default());
    assert_eq!(f.scale, 60.0);
    let circle = shelves.iter().find(|e| e.name == "circle").unwrap();
    let (cx, cy) = f.px(5.0, 6.0);
    assert_eq!(
        (circle.num("cx"), circle.num("cy"), circle.num("r")),
        (cx, cy, 30.0)
    );
    let poly = shelves.iter().find(|e| e.name == "polygon").unwrap();
    let (x, y) = f.px(2.0, 5.0);
    assert!(
        poly.attr("points")
            .unwrap()
            .starts_with(&format!("{x},{y} "))
    );

    for sc in public_scenarios() {
        let els = parse(&render_full(&sc)).unwrap();
        let n = els.iter().filter(|e| e.has_class("shelf")).count();
        assert_eq!(n, sc.static_obstacles.len(), "{}", sc.name);
        let moving = els
            .iter()
            .filter(|e| e.has_class("person") || e.has_class("trolley"))
            .filter(|e| e.name != "g")
            .count();
        assert_eq!(moving, sc.dynamic_obstacles.len(), "{}", sc.name);
        let goals = els
            .iter()
            .filter(|e| e.name == "g" && e.has_class("goal"))
            .count();
        assert_eq!(goals, sc.goals.len(), "{}", sc.name);
    }
}

#[test]
fn y_grows_up_in_the_store_and_down_in_the_svg() {
    let sc = small(); // start (1, 1), goal (8, 9)
    let els = parse(&scenario_svg(&sc, None, None)).unwrap();
    let start = els.iter().find(|e| e.has_class("start")).unwrap();
    let goal = els.iter().find(|e| e.has_class("tolerance")).unwrap();
    assert!(start.num("cy") > goal.num("cy"), "low y is drawn lower");
    assert!(start.num("cx") < goal.num("cx"));
    let f = fit(sc.bounds, &SvgOptions::default());
    assert_eq!(start.num("cy"), TOP + 9.0 * f.scale);
}

#[test]
fn contours_and_arrows_appear_only_with_a_field() {
    let sc = small();
    let field = test_field(&sc);
    let with = parse(&scenario_svg(&sc, None, Some(&field))).unwrap();
    let contours: Vec<&El> = with.iter().filter(|e| e.has_class("contour")).collect();
    assert!(contours.len() >= 6, "{} contour levels", contours.len());
    assert!(with.iter().any(|e| e.has_class("arrows")));
    // Log levels: the obstacle term spans decades over the bowl.
    let levels: Vec<f64> = contours
        .iter()
        .map(|e| e.attr("data-level").unwrap().parse().unwrap())
        .collect();
    assert!(levels.windows(2).all(|w| w[0] < w[1]));
    assert!(levels.last().unwrap() / levels[0] > 100.0, "{levels:?}");
    assert!(
        with.iter()
            .any(|e| e.name == "text" && e.text.contains("(log)"))
    );

    let without = parse(&scenario_svg(&sc, None, None)).unwrap();
    assert!(
        !without
            .iter()
            .any(|e| e.has_class("contour") || e.has_class("arrows"))
    );

    let opts = SvgOptions {
        arrows: false,
        ..SvgOptions::default()
    };
    let only = parse(&scenario_svg_with(&sc, None, Some(&field), &opts)).unwrap();
    assert!(only.iter().any(|e| e.has_class("contour")));
    assert!(!only.iter().any(|e| e.has_class("arrows")));
}

#[test]
fn contour_lines_lie_on_their_level() {
    // Read a contour back out of the SVG and check its points against the test potential.
    let sc = small();
    let field = test_field(&sc);
    let els = parse(&scenario_svg(&sc, None, Some(&field))).unwrap();
    let f = fit(sc.bounds, &SvgOptions::default());
    let mut checked = 0;
    for e in els.iter().filter(|e| e.has_class("contour")) {
        let level: f64 = e.attr("data-level").unwrap().parse().unwrap();
        let d = e.attr("d").unwrap();
        for pair in d.split(['M', 'L', 'Z']).filter(|s| !s.is_empty()) {
            let mut it = pair.split(' ').map(|v| v.parse::<f64>().unwrap());
            let (px, py) = (it.next().unwrap(), it.next().unwrap());
            let (x, y) = ((px - LEFT) / f.scale, (f.y_max - (py - TOP) / f.scale));
            let Some(u) = test_potential(&sc, [x, y]) else {
                continue;
            };
            // Level labels carry 3 significant digits; cells are 1/16 m; allow 8 %.
            if u < 50.0 {
                assert!(
                    (u / level - 1.0).abs() < 0.08,
                    "U({x:.2},{y:.2}) = {u} on level {level}"
                );
                checked += 1;
            }
        }
    }
    assert!(checked > 200, "{checked}");
}

#[test]
fn names_and_descriptions_are_escaped() {
    let mut sc = small();
    sc.name = r#"a<b & "c" 'd'>"#.into();
    sc.description = "x < y && \u{1} </svg>".into();
    let svg = scenario_svg(&sc, None, None);
    let els = parse(&svg).unwrap();
    let title = els.iter().find(|e| e.name == "title").unwrap();
    assert_eq!(title.text, sc.name);
    assert!(svg.contains("a&lt;b &amp; &quot;c&quot; &apos;d&apos;&gt;"));
    assert_eq!(svg.matches("</svg>").count(), 1);
    let labels = [("till <1> & co".to_string(), [1.0, 1.0])];
    parse(&floor_svg(sc.bounds, &sc.static_obstacles, &labels)).unwrap();
}

#[test]
fn output_is_deterministic() {
    for sc in public_scenarios().iter().take(4) {
        assert_eq!(render_full(sc), render_full(sc), "{}", sc.name);
    }
}

#[test]
fn the_store_figure_stays_small() {
    let Some(sc) = public_scenarios()
        .into_iter()
        .find(|s| s.name == "paper-4.2-supermarket-dynamic")
    else {
        return;
    };
    let svg = render_full(&sc);
    assert!(svg.len() < 1_500_000, "{} bytes", svg.len());
    // Even at the finest sampling allowed.
    let field = test_field(&sc);
    let opts = SvgOptions {
        contour_samples: 400,
        arrows_across: 80,
        ..SvgOptions::default()
    };
    let svg = scenario_svg_with(&sc, None, Some(&field), &opts);
    assert!(
        svg.len() < 1_500_000,
        "{} bytes at full resolution",
        svg.len()
    );
}

#[test]
fn a_long_fine_path_stays_small() {
    // 180 s at dt = 0.01 s: 18 001 rows along a gentle S-curve over a 60 × 40 m floor.
    let mut sc = small();
    sc.bounds = [[0.0, 0.0], [60.0, 40.0]];
    let path: Vec<[Real; 3]> = (0..=18_000)
        .map(|k| {
            let t = k as f32 * 0.01;
            [t, 2.0 + t / 3.2, 20.0 + 8.0 * (t / 30.0).sin()]
        })
        .collect();
    let r = PlanResult {
        scenario: sc.name.clone(),
        reached: true,
        time_s: Some(180.0),
        path,
        path_length_m: 60.0,
        min_clearance_m: 1.0,
        local_minimum_escapes: 0,
        compute_ms: 0.0,
    };
    let svg = scenario_svg(&sc, Some(&r), None);
    parse(&svg).unwrap();
    // Unsimplified, the halo alone would be 18 001 points (~250 kB).
    assert!(svg.len() < 60_000, "{} bytes", svg.len());
}

#[test]
fn the_path_is_drawn_with_time_markers_and_ghosts() {
    let sc = small();
    let r = test_result(&sc);
    let els = parse(&scenario_svg(&sc, Some(&r), None)).unwrap();
    let t_end = f64::from(r.path.last().unwrap()[0]);
    let markers = els
        .iter()
        .filter(|e| e.name == "text" && e.text.ends_with(" s") && e.attr("font-size") == Some("9"))
        .count();
    assert!(markers >= 4, "{markers} labels for a {t_end} s path");
    let ghosts: Vec<&El> = els.iter().filter(|e| e.has_class("ghost")).collect();
    assert!(!ghosts.is_empty() && ghosts.len() <= 5);
    // The person stops at 8 s: its dashed stop outline is drawn.
    assert!(els.iter().any(|e| e.has_class("stop")));
    assert!(els.iter().any(|e| e.has_class("track")));
    // A result without rows, and malformed numbers, still draw.
    let mut bad = r.clone();
    bad.path.clear();
    parse(&scenario_svg(&sc, Some(&bad), None)).unwrap();
    let mut nan = r;
    nan.path[1] = [f32::NAN, 1.0, f32::INFINITY];
    parse(&scenario_svg(&sc, Some(&nan), None)).unwrap();
}

#[test]
fn close_encounters_are_annotated_with_their_clearance() {
    let (mut sc, r) = encounter_fixture();
    let far = MovingShape {
        shape: Shape::Circle {
            center: [5.0, 9.0],
            radius: 0.3,
        },
        kind: ObstacleKind::Trolley,
        ..sc.dynamic_obstacles[0].clone()
    };
    sc.dynamic_obstacles.push(far);
    let els = parse(&scenario_svg(&sc, Some(&r), None)).unwrap();
    let labels: Vec<&El> = els
        .iter()
        .filter(|e| e.name == "title" && e.text.starts_with("closest approach"))
        .collect();
    assert_eq!(labels.len(), 1, "only the near one is an encounter");
    assert_eq!(labels[0].text, "closest approach: 0.45 m at 4 s");
    assert!(els.iter().any(|e| e.name == "text" && e.text == "0.45 m"));
    let ghost = els.iter().find(|e| e.has_class("closest")).unwrap();
    assert_eq!(ghost.attr("data-t"), Some("4"));
    let opts = SvgOptions {
        encounters: false,
        ..SvgOptions::default()
    };
    let els = parse(&scenario_svg_with(&sc, Some(&r), None, &opts)).unwrap();
    assert!(
        !els.iter()
            .any(|e| e.has_class("approach") || e.has_class("closest"))
    );
}

fn encounter_fixture() -> (Scenario, PlanResult) {
    let mut sc = small();
    sc.dynamic_obstacles = vec![MovingShape {
        shape: Shape::Circle {
            center: [5.0, 4.0],
            radius: 0.3,
        },
        velocity: [0.0, 0.0],
        start_after_s: 0.0,
        stop_after_s: None,
        kind: ObstacleKind::Person,
    }];
    // Along y = 3 at 1 m/s: 1 m below the person's centre at t = 4 s.
    let path = (0..=8).map(|k| [k as Real, 1.0 + k as Real, 3.0]).collect();
    let r = PlanResult {
        scenario: sc.name.clone(),
        reached: true,
        time_s: Some(8.0),
        path,
        path_length_m: 8.0,
        min_clearance_m: 0.45,
        local_minimum_escapes: 0,
        compute_ms: 0.0,
    };
    (sc, r)
}

#[test]
fn a_snapshot_shows_the_scene_at_its_time() {
    let (mut sc, r) = encounter_fixture();
    sc.dynamic_obstacles[0].velocity = [0.5, 0.0]; // walks right from (5, 4)
    let opts = SvgOptions {
        at_time_s: Some(2.5),
        ..SvgOptions::default()
    };
    let els = parse(&scenario_svg_with(&sc, Some(&r), None, &opts)).unwrap();
    let f = fit(sc.bounds, &opts);
    let title = els.iter().find(|e| e.name == "title").unwrap();
    assert_eq!(title.text, "small — t = 2.5 s");
    // The person where it is at 2.5 s, (6.25, 4), and a faint outline where it started.
    let person = els
        .iter()
        .find(|e| e.name == "circle" && e.has_class("person"))
        .unwrap();
    let (cx, cy) = f.px(6.25, 4.0);
    assert_eq!((person.num("cx"), person.num("cy")), (cx, cy));
    let origin = els.iter().find(|e| e.has_class("origin")).unwrap();
    assert_eq!(origin.num("cx"), f.px(5.0, 4.0).0);
    // The trolley at (3.5, 3): the path so far ends there, and no marker lies beyond.
    let end = els.iter().find(|e| e.has_class("end")).unwrap();
    assert_eq!((end.num("cx"), end.num("cy")), f.px(3.5, 3.0));
    let markers: Vec<&str> = els
        .iter()
        .filter(|e| e.name == "text" && e.text.ends_with(" s") && e.attr("font-size") == Some("9"))
        .map(|e| e.text.as_str())
        .collect();
    assert_eq!(markers, ["1 s", "2 s"], "markers up to 2.5 s only");
    // The legend says when, and colours keep the whole run's 8 s scale.
    assert!(els.iter().any(|e| e.text == "person (at t = 2.5 s)"));
    assert!(els.iter().any(|e| e.text == "8"), "time scale to 8 s");
    // No snapshot, or a NaN time: as before.
    let nan = SvgOptions {
        at_time_s: Some(f32::NAN),
        ..SvgOptions::default()
    };
    parse(&scenario_svg_with(&sc, Some(&r), None, &nan)).unwrap();
}

#[test]
fn an_animated_figure_has_consistent_key_frames() {
    let (mut sc, r) = encounter_fixture();
    sc.dynamic_obstacles[0].velocity = [0.5, 0.0];
    sc.dynamic_obstacles[0].start_after_s = 2.0;
    sc.dynamic_obstacles[0].stop_after_s = Some(6.0);
    let opts = SvgOptions {
        animate_speedup: Some(2.0),
        ..SvgOptions::default()
    };
    let els = parse(&scenario_svg_with(&sc, Some(&r), None, &opts)).unwrap();
    let f = fit(sc.bounds, &opts);
    // The person: still, moving 2–6 s, still to the end at 8 s; played at 2× → 4 s loop.
    let t = els.iter().find(|e| e.name == "animateTransform").unwrap();
    assert_eq!(t.attr("keyTimes"), Some("0;0.25;0.75;1"));
    assert_eq!(t.attr("values"), Some("0 0;0 0;120 0;120 0")); // 2 m at 60 px/m
    assert_eq!(t.attr("dur"), Some("4s"));
    // The trolley: one key frame per row, from the start to the end of the path.
    let cx = els
        .iter()
        .find(|e| e.name == "animate" && e.attr("attributeName") == Some("cx"))
        .unwrap();
    let values: Vec<f64> = cx
        .attr("values")
        .unwrap()
        .split(';')
        .map(|v| v.parse().unwrap())
        .collect();
    let keys: Vec<&str> = cx.attr("keyTimes").unwrap().split(';').collect();
    assert_eq!(values.len(), r.path.len());
    assert_eq!(keys.len(), values.len());
    assert_eq!((keys[0], keys[keys.len() - 1]), ("0", "1"));
    assert_eq!(values[0], f.px(1.0, 3.0).0);
    assert_eq!(values[values.len() - 1], f.px(9.0, 3.0).0);
    // Off by default, and with a snapshot.
    let still = parse(&scenario_svg(&sc, Some(&r), None)).unwrap();
    assert!(!still.iter().any(|e| e.name.starts_with("animate")));
    let snap = SvgOptions {
        at_time_s: Some(3.0),
        ..opts
    };
    let els = parse(&scenario_svg_with(&sc, Some(&r), None, &snap)).unwrap();
    assert!(!els.iter().any(|e| e.name.starts_with("animate")));
}

#[test]
fn the_iteration_chart_recomputes_clearance_and_speed() {
    let (sc, r) = encounter_fixture();
    let els = parse(&iteration_svg(&sc, &r, None)).unwrap();
    let panels: Vec<&El> = els.iter().filter(|e| e.has_class("panel")).collect();
    assert_eq!(panels.len(), 2, "speed and clearance without a field");
    // Walls: x = 1 → 0.75 m; the person: 1 − 0.3 − 0.25 = 0.45 m at t = 4 s.
    let min = els.iter().find(|e| e.has_class("min")).unwrap();
    assert_eq!(min.attr("data-value"), Some("0.45"));
    assert!(els.iter().any(|e| e.text == "min 0.45 m at 4 s"));
    // Radii are f32: 0.3 is 0.30000001, so compare to 1e-6.
    // Radii are f32 (0.3 is 0.30000001), hence 1e-6.
    assert!((chart::clearance(&sc, [1.0, 3.0], 0.0) - 0.75).abs() < 1e-6);
    assert!((chart::clearance(&sc, [5.0, 3.0], 4.0) - 0.45).abs() < 1e-6);

    let field = test_field(&sc);
    let els = parse(&iteration_svg(&sc, &r, Some(&field))).unwrap();
    assert_eq!(els.iter().filter(|e| e.has_class("panel")).count(), 3);
    for sc in public_scenarios() {
        let r = test_result(&sc);
        let f = test_field(&sc);
        parse(&iteration_svg(&sc, &r, Some(&f))).unwrap_or_else(|e| panic!("{}: {e}", sc.name));
    }
    // Degenerate results draw too.
    let mut empty = r;
    empty.path.clear();
    parse(&iteration_svg(&sc, &empty, None)).unwrap();
}

#[test]
fn malformed_scenarios_still_draw() {
    let mut sc = small();
    sc.bounds = [[5.0, 5.0], [5.0, f32::NAN]];
    sc.static_obstacles.push(Shape::Polygon(vec![]));
    sc.dynamic_obstacles[0].stop_after_s = Some(-3.0);
    sc.goals.clear();
    let field = |_: Point2<Real>| {
        Some(FieldSample {
            potential: f32::NAN,
            force: [f32::INFINITY, 0.0],
        })
    };
    parse(&scenario_svg(&sc, None, Some(&field))).unwrap();
}

#[test]
fn the_field_is_sampled_a_bounded_number_of_times() {
    // A 60 × 40 m floor: 161 × 108 contour samples and 24 × 16 arrows, whatever the sampler.
    let mut sc = small();
    sc.bounds = [[0.0, 0.0], [60.0, 40.0]];
    let calls = std::cell::Cell::new(0_usize);
    let field = |p: Point2<Real>| {
        calls.set(calls.get() + 1);
        Some(FieldSample {
            potential: p.x + 1.0,
            force: [1.0, 0.0],
        })
    };
    let svg = scenario_svg(&sc, None, Some(&field));
    assert_eq!(calls.get(), 161 * 108 + 24 * 16);
    assert!(svg.len() < 300_000, "{}", svg.len());
    // The floor's long side decides; a tiny floor is capped by the 4 cm cell instead.
    sc.bounds = [[0.0, 0.0], [2.0, 1.0]];
    calls.set(0);
    scenario_svg(&sc, None, Some(&field));
    assert_eq!(calls.get(), 51 * 26 + 24 * 12);
}

#[test]
fn floor_svg_draws_obstacles_and_places() {
    let sc = small();
    let labels = vec![
        ("till 1".to_string(), [9.0, 1.0]),
        ("pickup bay".to_string(), [1.0, 9.0]),
    ];
    let els = parse(&floor_svg(sc.bounds, &sc.static_obstacles, &labels)).unwrap();
    assert_eq!(els.iter().filter(|e| e.has_class("shelf")).count(), 2);
    assert_eq!(els.iter().filter(|e| e.has_class("place")).count(), 2);
    assert!(els.iter().any(|e| e.text == "pickup bay"));
    // The overlay group maps metres to pixels exactly as the drawing does.
    let overlay = els.iter().find(|e| e.has_class("overlay")).unwrap();
    let m: Vec<f64> = overlay.attr("transform").unwrap()["matrix(".len()..]
        .trim_end_matches(')')
        .split(' ')
        .map(|v| v.parse().unwrap())
        .collect();
    let f = fit(sc.bounds, &SvgOptions::default());
    let (x, y) = (8.0, 9.0);
    let (px, py) = f.px(x, y);
    assert!((m[0] * x + m[4] - px).abs() < 0.01 && (m[3] * y + m[5] - py).abs() < 0.01);
    let floor = els.iter().find(|e| e.has_class("floor")).unwrap();
    assert_eq!(floor.attr("data-bounds"), Some("0 0 10 10"));
}

/// Writes every public scenario to `/tmp/tillway-svg/NAME.svg` (with the test field and the
/// stand-in path) for a human to look at, e.g. `rsvg-convert -o x.png x.svg`.
#[test]
fn render_public_scenarios_to_tmp() {
    let dir = std::path::Path::new("/tmp/tillway-svg");
    if std::fs::create_dir_all(dir).is_err() {
        return;
    }
    for sc in public_scenarios() {
        let svg = render_full(&sc);
        std::fs::write(dir.join(format!("{}.svg", sc.name)), &svg).unwrap();
        let plain = scenario_svg(&sc, None, None);
        std::fs::write(dir.join(format!("{}.plain.svg", sc.name)), &plain).unwrap();
    }
    let sc = public_scenarios()
        .into_iter()
        .find(|s| s.name == "paper-4.2-supermarket-dynamic");
    if let Some(sc) = sc {
        let labels = vec![
            ("till 1".to_string(), [58.5, 20.0]),
            ("queue start".to_string(), [46.5, 20.0]),
        ];
        let svg = floor_svg(sc.bounds, &sc.static_obstacles, &labels);
        std::fs::write(dir.join("floor.svg"), svg).unwrap();
    }
}
