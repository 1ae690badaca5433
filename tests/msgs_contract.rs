//! The Rust message types against `msgs/msg/*.msg`: same fields, same order, same types. The
//! Rust side is read from the types' own `Deserialize` derive (a probing deserializer records
//! which field names it is asked for and which primitive each one reads), so no hand-written
//! copy of either side exists here.

use std::path::Path;

use gridsentry::msgs::{self, RosMessage};
use serde::Deserialize;
use serde::de::{self, DeserializeSeed, IntoDeserializer, MapAccess, SeqAccess, Visitor};

#[derive(Debug, PartialEq, Clone)]
enum Shape {
    Unknown,
    Prim(&'static str),
    Seq(Box<Shape>),
    Struct(&'static str, Vec<(String, Shape)>),
}

#[derive(Debug)]
struct ProbeError(String);
impl std::fmt::Display for ProbeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}
impl std::error::Error for ProbeError {}
impl de::Error for ProbeError {
    fn custom<T: std::fmt::Display>(msg: T) -> Self {
        ProbeError(msg.to_string())
    }
}

struct Probe<'a>(&'a mut Shape);

macro_rules! prim {
    ($method:ident, $ros:literal, $visit:ident, $value:expr) => {
        fn $method<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, ProbeError> {
            *self.0 = Shape::Prim($ros);
            visitor.$visit($value)
        }
    };
}

impl<'de> de::Deserializer<'de> for Probe<'_> {
    type Error = ProbeError;
    fn deserialize_any<V: Visitor<'de>>(self, _: V) -> Result<V::Value, ProbeError> {
        Err(ProbeError(
            "a type the message contract has no mapping for".into(),
        ))
    }
    prim!(deserialize_bool, "bool", visit_bool, false);
    prim!(deserialize_u8, "uint8", visit_u8, 0);
    prim!(deserialize_i32, "int32", visit_i32, 0);
    prim!(deserialize_u32, "uint32", visit_u32, 0);
    prim!(deserialize_u64, "uint64", visit_u64, 0);
    prim!(deserialize_i64, "int64", visit_i64, 0);
    prim!(deserialize_f32, "float32", visit_f32, 0.0);
    prim!(deserialize_f64, "float64", visit_f64, 0.0);
    prim!(deserialize_string, "string", visit_string, String::new());
    prim!(deserialize_str, "string", visit_string, String::new());
    fn deserialize_seq<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, ProbeError> {
        let mut elem = Shape::Unknown;
        let value = visitor.visit_seq(OneElement {
            elem: &mut elem,
            done: false,
        })?;
        *self.0 = Shape::Seq(Box::new(elem));
        Ok(value)
    }
    fn deserialize_struct<V: Visitor<'de>>(
        self,
        name: &'static str,
        fields: &'static [&'static str],
        visitor: V,
    ) -> Result<V::Value, ProbeError> {
        let mut shapes = vec![Shape::Unknown; fields.len()];
        let value = visitor.visit_map(Fields {
            fields,
            shapes: &mut shapes,
            next: 0,
        })?;
        *self.0 = Shape::Struct(
            name,
            fields.iter().map(|f| f.to_string()).zip(shapes).collect(),
        );
        Ok(value)
    }
    serde::forward_to_deserialize_any! {
        i8 i16 u16 i128 u128 char bytes byte_buf option unit unit_struct newtype_struct tuple
        tuple_struct map enum identifier ignored_any
    }
}

struct OneElement<'a> {
    elem: &'a mut Shape,
    done: bool,
}
impl<'de> SeqAccess<'de> for OneElement<'_> {
    type Error = ProbeError;
    fn next_element_seed<T: DeserializeSeed<'de>>(
        &mut self,
        seed: T,
    ) -> Result<Option<T::Value>, ProbeError> {
        if self.done {
            return Ok(None);
        }
        self.done = true;
        seed.deserialize(Probe(self.elem)).map(Some)
    }
}

struct Fields<'a> {
    fields: &'static [&'static str],
    shapes: &'a mut [Shape],
    next: usize,
}
impl<'de> MapAccess<'de> for Fields<'_> {
    type Error = ProbeError;
    fn next_key_seed<K: DeserializeSeed<'de>>(
        &mut self,
        seed: K,
    ) -> Result<Option<K::Value>, ProbeError> {
        match self.fields.get(self.next) {
            Some(f) => seed.deserialize((*f).into_deserializer()).map(Some),
            None => Ok(None),
        }
    }
    fn next_value_seed<V: DeserializeSeed<'de>>(
        &mut self,
        seed: V,
    ) -> Result<V::Value, ProbeError> {
        let k = self.next;
        self.next += 1;
        seed.deserialize(Probe(&mut self.shapes[k]))
    }
}

fn rust_shape<M: RosMessage>() -> Shape {
    let mut shape = Shape::Unknown;
    M::deserialize(Probe(&mut shape)).expect("probe the Rust type");
    shape
}

/// The fields of a `.msg` file: (type, name), constants and comments skipped.
fn msg_fields(text: &str) -> Vec<(String, String)> {
    text.lines()
        .map(|l| l.split('#').next().unwrap_or("").trim())
        .filter(|l| !l.is_empty() && !l.contains('='))
        .map(|l| {
            let mut it = l.split_whitespace();
            let ty = it.next().expect("type").to_string();
            let name = it.next().expect("name").to_string();
            assert!(it.next().is_none(), "unexpected tokens in {l:?}");
            (ty, name)
        })
        .collect()
}

fn msg_text(name: &str) -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("msgs/msg/{name}.msg"));
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Check a Rust shape against the `.msg` type name, recursing into nested gridsentry types.
fn check(ty: &str, shape: &Shape, path: &str) {
    if let Some(elem) = ty.strip_suffix("[]") {
        let Shape::Seq(inner) = shape else {
            panic!("{path}: .msg says {ty}, Rust has {shape:?}");
        };
        return check(elem, inner, path);
    }
    match shape {
        Shape::Prim(p) => assert_eq!(*p, ty, "{path}: .msg type {ty}, Rust {p}"),
        Shape::Struct(rust_name, fields) => {
            let (text, msg_name) = if ty == "builtin_interfaces/Time" {
                ("int32 sec\nuint32 nanosec\n".to_string(), "Time")
            } else {
                (msg_text(ty), ty)
            };
            assert_eq!(
                *rust_name, msg_name,
                "{path}: .msg type {ty}, Rust struct {rust_name}"
            );
            let want = msg_fields(&text);
            let got: Vec<&String> = fields.iter().map(|(n, _)| n).collect();
            let want_names: Vec<&String> = want.iter().map(|(_, n)| n).collect();
            assert_eq!(
                got, want_names,
                "{path}: field names/order differ from {ty}.msg"
            );
            for ((fty, fname), (_, fshape)) in want.iter().zip(fields) {
                check(fty, fshape, &format!("{path}.{fname}"));
            }
        }
        other => panic!("{path}: .msg type {ty}, Rust {other:?}"),
    }
}

fn check_type<M: RosMessage>() {
    check(M::NAME, &rust_shape::<M>(), M::NAME);
    assert_eq!(
        M::DEFINITION,
        msg_text(M::NAME),
        "embedded text of {}",
        M::NAME
    );
}

#[test]
fn every_rust_type_matches_its_msg_file() {
    check_type::<msgs::GridInfo>();
    check_type::<msgs::GridTelemetry>();
    check_type::<msgs::GridAction>();
    check_type::<msgs::Candidate>();
    check_type::<msgs::Recommendation>();
    check_type::<msgs::GridEvent>();
    check_type::<msgs::NodeStatus>();
}

#[test]
fn every_msg_file_has_a_rust_type_and_is_in_cmakelists() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("msgs/msg");
    let cmake = std::fs::read_to_string(dir.join("../CMakeLists.txt")).expect("CMakeLists.txt");
    let known = [
        "GridInfo",
        "GridTelemetry",
        "GridAction",
        "Candidate",
        "Recommendation",
        "GridEvent",
        "NodeStatus",
    ];
    let mut found = Vec::new();
    for entry in std::fs::read_dir(&dir).expect("msgs/msg") {
        let name = entry
            .expect("entry")
            .file_name()
            .to_string_lossy()
            .to_string();
        if let Some(stem) = name.strip_suffix(".msg") {
            assert!(known.contains(&stem), "{name} has no Rust type in src/msgs");
            assert!(
                cmake.contains(&format!("\"msg/{name}\"")),
                "{name} missing from CMakeLists.txt"
            );
            found.push(stem.to_string());
        }
    }
    assert_eq!(found.len(), known.len());
}

#[test]
fn constants_in_msg_files_match_the_rust_constants() {
    let consts = |name: &str| -> Vec<(String, u8)> {
        msg_text(name)
            .lines()
            .filter_map(|l| {
                let l = l.split('#').next()?.trim();
                let (lhs, rhs) = l.split_once('=')?;
                let cname = lhs.split_whitespace().nth(1)?.to_string();
                Some((cname, rhs.trim().parse().ok()?))
            })
            .collect()
    };
    use msgs::{action_kind as a, event_kind as e, reason as r};
    let action: Vec<(String, u8)> = [
        ("KIND_DO_NOTHING", a::DO_NOTHING),
        ("KIND_TOPOLOGY", a::TOPOLOGY),
        ("KIND_RECONNECT", a::RECONNECT),
        ("KIND_REDISPATCH", a::REDISPATCH),
        ("KIND_STORAGE", a::STORAGE),
        ("KIND_CURTAIL", a::CURTAIL),
    ]
    .map(|(n, v)| (n.to_string(), v))
    .to_vec();
    assert_eq!(consts("GridAction"), action);
    let reasons: Vec<(String, u8)> = [
        ("REASON_SAFE", r::SAFE),
        ("REASON_POLICY", r::POLICY),
        ("REASON_GUARD", r::GUARD),
        ("REASON_RECONNECT", r::RECONNECT),
        ("REASON_NO_SAFE_ACTION", r::NO_SAFE_ACTION),
        ("REASON_BUDGET_EXHAUSTED", r::BUDGET_EXHAUSTED),
    ]
    .map(|(n, v)| (n.to_string(), v))
    .to_vec();
    assert_eq!(consts("Recommendation"), reasons);
    let events: Vec<(String, u8)> = [
        ("SCENARIO_START", e::SCENARIO_START),
        ("SCENARIO_END", e::SCENARIO_END),
        ("ADVERSARY_TRIP", e::ADVERSARY_TRIP),
        ("PROTECTION_TRIP", e::PROTECTION_TRIP),
        ("GAME_OVER", e::GAME_OVER),
        ("ACTION_APPLIED", e::ACTION_APPLIED),
        ("ACTION_REJECTED", e::ACTION_REJECTED),
    ]
    .map(|(n, v)| (n.to_string(), v))
    .to_vec();
    assert_eq!(consts("GridEvent"), events);
}

#[test]
fn schemas_embed_the_dependency_closure() {
    let s = msgs::Recommendation::schema();
    let sep = "=".repeat(80);
    for dep in [
        "builtin_interfaces/Time",
        "gridsentry_msgs/GridAction",
        "gridsentry_msgs/Candidate",
    ] {
        assert!(s.contains(&format!("{sep}\nMSG: {dep}\n")), "missing {dep}");
    }
    assert!(s.starts_with(msgs::definitions::RECOMMENDATION));
    assert_eq!(
        msgs::GridTelemetry::dds_type(),
        "gridsentry_msgs::msg::dds_::GridTelemetry_"
    );
}

#[test]
fn cdr_round_trip_and_bad_payloads() {
    let t = msgs::GridTelemetry {
        seq: 7,
        grid_id: "g".into(),
        a_or: vec![1.5, 2.5],
        line_status: vec![true, false],
        ..Default::default()
    };
    let bytes = msgs::to_cdr(&t).expect("encode");
    assert_eq!(&bytes[..4], &msgs::CDR_LE_HEADER);
    let back: msgs::GridTelemetry = msgs::from_cdr(&bytes).expect("decode");
    assert_eq!(back, t);
    assert!(msgs::from_cdr::<msgs::GridTelemetry>(&bytes[..2]).is_err());
    assert!(msgs::from_cdr::<msgs::GridTelemetry>(&bytes[..bytes.len() / 2]).is_err());
    let mut wrong = bytes.clone();
    wrong[1] = 0x07;
    assert!(msgs::from_cdr::<msgs::GridTelemetry>(&wrong).is_err());
}

/// Whether `head` reads a leading part of what `full` reads: the same fields in the same order,
/// the last of which may itself be a leading part of a struct.
fn is_leading_part(head: &Shape, full: &Shape) -> bool {
    match (head, full) {
        (Shape::Struct(_, h), Shape::Struct(_, f)) => {
            let Some(((last_name, last), rest)) = h.split_last() else {
                return true;
            };
            h.len() <= f.len()
                && rest[..] == f[..rest.len()]
                && *last_name == f[rest.len()].0
                && (*last == f[rest.len()].1 || is_leading_part(last, &f[rest.len()].1))
        }
        _ => false,
    }
}

fn probe<'de, T: Deserialize<'de>>() -> Shape {
    let mut shape = Shape::Unknown;
    T::deserialize(Probe(&mut shape)).expect("probe the head type");
    shape
}

#[test]
fn message_heads_decode_from_full_payloads() {
    let telemetry_head = probe::<msgs::TelemetryHead>();
    let telemetry = rust_shape::<msgs::GridTelemetry>();
    assert!(is_leading_part(&telemetry_head, &telemetry));
    assert_ne!(telemetry_head, telemetry);
    let recommendation_head = probe::<msgs::RecommendationHead>();
    assert!(is_leading_part(
        &recommendation_head,
        &rust_shape::<msgs::Recommendation>()
    ));
    // A head that skips or reorders a field is caught.
    let Shape::Struct(name, mut fields) = telemetry_head.clone() else {
        panic!("a struct");
    };
    fields.swap(1, 2);
    assert!(!is_leading_part(&Shape::Struct(name, fields), &telemetry));

    let t = msgs::GridTelemetry {
        seq: 9,
        grid_id: "g".into(),
        scenario: "s".into(),
        step: 3,
        a_or: vec![1.5, 2.5],
        p_ex: vec![-1.0, 4.0],
        line_status: vec![true, false],
        topo_vect: vec![1, 2, 1],
        load_p_forecast: vec![3.0; 24],
        gen_v_forecast: vec![1.0; 12],
        storage_charge: vec![2.0; 2],
        storage_power: vec![-0.5; 2],
        curtailment_limit: vec![1.0; 12],
        curtailment_mw: vec![0.0; 12],
        gen_p_delta: vec![0.0; 12],
        ..Default::default()
    };
    let bytes = msgs::to_cdr(&t).expect("encode");
    let decoded: msgs::TelemetryHead = msgs::from_cdr(&bytes).expect("decode the head");
    assert_eq!(decoded, t.head());
    let r = msgs::Recommendation {
        telemetry_seq: 9,
        step: 3,
        model_id: "m".into(),
        action: msgs::GridAction {
            kind: msgs::action_kind::TOPOLOGY,
            description: "substation 4".into(),
            set_bus: vec![1, 2],
            ..Default::default()
        },
        candidates: vec![Default::default(); 3],
        ..Default::default()
    };
    let bytes = msgs::to_cdr(&r).expect("encode");
    let decoded: msgs::RecommendationHead = msgs::from_cdr(&bytes).expect("decode the head");
    assert_eq!(decoded, r.head());
    assert_eq!(decoded.action.kind, msgs::action_kind::TOPOLOGY);
}
