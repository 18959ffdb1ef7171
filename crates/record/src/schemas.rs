//! JSON Schemas of sinew's own channels (schema encoding `jsonschema`).

const VEC3: &str = r#"{"type":"array","items":{"type":"number"},"minItems":3,"maxItems":3}"#;
const NUMBERS: &str = r#"{"type":"array","items":{"type":"number"}}"#;

fn object(title: &str, props: &[(&str, String)]) -> String {
    let p: Vec<String> = props.iter().map(|(k, v)| format!("\"{k}\":{v}")).collect();
    let req: Vec<String> = props.iter().map(|(k, _)| format!("\"{k}\"")).collect();
    format!(
        r#"{{"$schema":"https://json-schema.org/draft/2020-12/schema","title":"{title}","type":"object","properties":{{{}}},"required":[{}]}}"#,
        p.join(","),
        req.join(",")
    )
}

fn num(unit: &str) -> String {
    format!(r#"{{"type":"number","description":"{unit}"}}"#)
}

fn int() -> String {
    r#"{"type":"integer","minimum":0}"#.into()
}

fn nullable(s: &str) -> String {
    format!(r#"{{"anyOf":[{s},{{"type":"null"}}]}}"#)
}

/// The JSON Schema of a sinew schema name.
pub(crate) fn json_schema(name: &str) -> String {
    let head = [("run", int()), ("k", int()), ("t", num("s"))];
    let with = |title: &str, rest: Vec<(&str, String)>| {
        let mut v: Vec<(&str, String)> = head.to_vec();
        v.extend(rest);
        object(title, &v)
    };
    match name {
        "sinew.Run" => object(
            name,
            &[
                ("run", int()),
                ("scenario", r#"{"type":"string"}"#.into()),
                ("steps", int()),
                ("q0", NUMBERS.into()),
                ("dt", num("s")),
                ("actuator_lag", num("s")),
                ("warmup", num("s")),
                ("deadline", num("s")),
                ("terminal_tolerance", num("m")),
                ("target_offset", VEC3.into()),
                ("time_offset", num("s")),
            ],
        ),
        "sinew.LandmarkFrame" => object(
            name,
            &[
                ("run", int()),
                ("k", int()),
                (
                    "frame",
                    r#"{"type":"object","description":"one line of the README's landmark stream (t, width, height, hands, q)"}"#
                        .into(),
                ),
            ],
        ),
        "sinew.RawTarget" => with(
            name,
            vec![(
                "measurements",
                format!(
                    r#"{{"type":"array","items":{}}}"#,
                    object("RawMeasurement", &[("t", num("s")), ("position", VEC3.into())])
                ),
            )],
        ),
        "sinew.FilteredTarget" => with(
            name,
            vec![
                ("target", nullable(VEC3)),
                (
                    "palm",
                    nullable(&object(
                        "PalmState",
                        &[
                            ("t", num("s")),
                            ("position", VEC3.into()),
                            ("velocity", VEC3.into()),
                            ("position_covariance", NUMBERS.into()),
                            ("velocity_covariance", NUMBERS.into()),
                        ],
                    )),
                ),
            ],
        ),
        "sinew.Forecast" => with(
            name,
            vec![
                ("dt", num("s")),
                ("followed", r#"{"type":"boolean"}"#.into()),
                ("points", format!(r#"{{"type":"array","items":{VEC3}}}"#)),
            ],
        ),
        "sinew.Plan" => with(
            name,
            vec![
                ("dt", num("s")),
                ("nodes", format!(r#"{{"type":"array","items":{NUMBERS}}}"#)),
                ("tips", format!(r#"{{"type":"array","items":{VEC3}}}"#)),
                (
                    "report",
                    nullable(&object(
                        "Report",
                        &[
                            ("status", r#"{"type":"string"}"#.into()),
                            ("iterations", int()),
                            ("qp_iterations", int()),
                            ("objective", num("")),
                            ("terminal_error", num("m")),
                            ("terminal_slack", num("m")),
                            ("stationarity", nullable(&num(""))),
                            ("feasibility", nullable(&num(""))),
                            ("complementarity", nullable(&num(""))),
                            ("solve_time", num("s")),
                            ("kept_previous", r#"{"type":"boolean"}"#.into()),
                        ],
                    )),
                ),
            ],
        ),
        _ => with(
            "sinew.Step",
            vec![
                ("dt", num("s")),
                ("q", NUMBERS.into()),
                ("command", NUMBERS.into()),
                ("measured", NUMBERS.into()),
                ("tip", VEC3.into()),
                ("model_tip", nullable(VEC3)),
                ("target", VEC3.into()),
                ("truth", nullable(VEC3)),
                ("plan_time", num("s")),
                ("status", r#"{"type":"string"}"#.into()),
                ("bend", NUMBERS.into()),
                ("frames", int()),
            ],
        ),
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn schemas_are_json_objects() {
        for (_, name, enc) in crate::topics::ALL {
            if enc == "json" {
                let v: serde_json::Value = serde_json::from_str(&super::json_schema(name))
                    .unwrap_or_else(|e| panic!("{name}: {e}"));
                assert_eq!(v["title"], name);
                assert_eq!(v["type"], "object");
            }
        }
    }
}
