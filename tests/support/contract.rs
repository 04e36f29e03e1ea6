//! `api.yaml`, loaded once per test binary: the schemas every request and response is checked
//! against.

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::{Mutex, OnceLock};

use serde_json::Value;

/// `api.yaml` as JSON, with compiled response schemas.
pub struct Contract {
    pub doc: Value,
    validators: Mutex<HashMap<String, std::sync::Arc<jsonschema::Validator>>>,
}

pub fn api_yaml_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("api.yaml")
}

/// The contract, loaded once per test binary.
pub fn contract() -> &'static Contract {
    static C: OnceLock<Contract> = OnceLock::new();
    C.get_or_init(|| {
        let text = std::fs::read_to_string(api_yaml_path()).expect("api.yaml");
        let doc: Value = serde_yaml::from_str(&text).expect("api.yaml is YAML");
        Contract {
            doc,
            validators: Mutex::new(HashMap::new()),
        }
    })
}

/// Whether a concrete path matches a template such as `/api/v1/products/{gtin}`.
pub fn matches_template(template: &str, path: &str) -> bool {
    let path = path.split('?').next().unwrap_or(path);
    let t: Vec<&str> = template.split('/').collect();
    let p: Vec<&str> = path.split('/').collect();
    t.len() == p.len()
        && t.iter()
            .zip(&p)
            .all(|(a, b)| (a.starts_with('{') && a.ends_with('}') && !b.is_empty()) || a == b)
}

/// `s` as one segment of a JSON pointer into api.yaml, written in a `$ref` fragment.
pub fn pointer_escape(s: &str) -> String {
    // A JSON pointer inside a URI fragment: escape `~` and `/`, then percent-encode braces.
    s.replace('~', "~0")
        .replace('/', "~1")
        .replace('{', "%7B")
        .replace('}', "%7D")
}

impl Contract {
    /// The templated path of `api.yaml` that `path` is, preferring literal segments.
    pub fn template_for(&self, path: &str) -> Option<String> {
        let paths = self.doc["paths"].as_object()?;
        let mut best: Option<(&String, usize)> = None;
        for t in paths.keys() {
            if matches_template(t, path) {
                let literal = t.split('/').filter(|s| !s.starts_with('{')).count();
                if best.is_none_or(|(_, l)| literal > l) {
                    best = Some((t, literal));
                }
            }
        }
        best.map(|(t, _)| t.clone())
    }

    /// Panics if an accepted request body breaks its documented schema (the schema would then
    /// refuse input the server takes).
    pub fn check_request(&self, method: &str, path: &str, body: &Value) {
        let Some(template) = self.template_for(path) else {
            return;
        };
        let m = method.to_lowercase();
        let schema = &self.doc["paths"][&template][&m]["requestBody"]["content"]["application/json"]
            ["schema"];
        if schema.is_null() {
            return;
        }
        let pointer = format!(
            "#/paths/{}/{m}/requestBody/content/application~1json/schema",
            pointer_escape(&template)
        );
        let validator = self.validator(&pointer);
        let errors: Vec<String> = validator
            .iter_errors(body)
            .map(|e| format!("{} at {}", e, e.instance_path()))
            .collect();
        assert!(
            errors.is_empty(),
            "{method} {template}: an accepted body breaks the request schema:\n{}\nbody: {body}",
            errors.join("\n")
        );
    }

    /// What is wrong with `value` under the schema at `pointer` (a JSON pointer into api.yaml).
    pub fn errors_at(&self, pointer: &str, value: &Value) -> Vec<String> {
        self.validator(pointer)
            .iter_errors(value)
            .map(|e| format!("{} at {}", e, e.instance_path()))
            .collect()
    }

    fn validator(&self, pointer: &str) -> std::sync::Arc<jsonschema::Validator> {
        let mut cache = self.validators.lock().unwrap();
        cache
            .entry(pointer.to_owned())
            .or_insert_with(|| {
                let mut root = self.doc.clone();
                root["$schema"] = "https://json-schema.org/draft/2020-12/schema".into();
                root["$ref"] = pointer.into();
                std::sync::Arc::new(
                    jsonschema::draft202012::new(&root)
                        .unwrap_or_else(|e| panic!("schema at {pointer}: {e}")),
                )
            })
            .clone()
    }

    /// Panics unless `status` is documented for the operation and `body` matches its schema.
    pub fn check(&self, method: &str, path: &str, status: u16, content_type: &str, body: &Value) {
        let Some(template) = self.template_for(path) else {
            if path.starts_with("/api/") {
                assert_eq!(
                    status, 404,
                    "{method} {path} is not in api.yaml but answered {status}"
                );
            }
            return;
        };
        let m = method.to_lowercase();
        let op = &self.doc["paths"][&template][&m];
        if op.is_null() {
            assert_eq!(
                status, 405,
                "{method} {template} is not in api.yaml but answered {status}"
            );
            return;
        }
        let code = status.to_string();
        let responses = &op["responses"];
        let key = if !responses[&code].is_null() {
            code
        } else if !responses["default"].is_null() {
            "default".to_owned()
        } else {
            panic!(
                "{method} {template}: status {status} is not documented in api.yaml; body {body}"
            );
        };
        let mut response = responses[&key].clone();
        if let Some(r) = response.get("$ref").and_then(Value::as_str) {
            let ptr = r.trim_start_matches('#');
            response = self
                .doc
                .pointer(ptr)
                .cloned()
                .expect("response $ref resolves");
        }
        let media = content_type
            .split(';')
            .next()
            .unwrap_or("")
            .trim()
            .to_owned();
        let Some(content) = response.get("content").and_then(Value::as_object) else {
            assert!(
                body.is_null() || body.as_str() == Some(""),
                "{method} {template} {status}: api.yaml documents no body"
            );
            return;
        };
        let Some(media_obj) = content.get(&media) else {
            panic!("{method} {template} {status}: content type {media} not documented");
        };
        if media_obj.get("schema").is_none() || !media.contains("json") {
            return;
        }
        let pointer = if responses[&key].get("$ref").is_some() {
            format!(
                "{}/content/{}/schema",
                responses[&key]["$ref"].as_str().unwrap_or(""),
                pointer_escape(&media)
            )
        } else {
            format!(
                "#/paths/{}/{m}/responses/{key}/content/{}/schema",
                pointer_escape(&template),
                pointer_escape(&media)
            )
        };
        let validator = self.validator(&pointer);
        let errors: Vec<String> = validator
            .iter_errors(body)
            .map(|e| format!("{} at {}", e, e.instance_path()))
            .collect();
        assert!(
            errors.is_empty(),
            "{method} {template} {status}: body breaks its schema:\n{}\nbody: {body}",
            errors.join("\n")
        );
    }
}
