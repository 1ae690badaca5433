//! A recorded `ros2msg` schema against this version's message definition: what a log reader
//! decodes with. Both texts are read into their CDR layout (the fields in order, nested types
//! expanded, comments and constants dropped) and compared:
//! - the same layout: the payloads decode as they are;
//! - the recorded layout is today's without some fields at the end of the top-level type (a log
//!   written before fields were appended there): each payload is completed with the CDR
//!   encoding of the missing fields' empty values (empty sequences and strings, zero scalars),
//!   which the contract reads as "not recorded" (msgs/README.md);
//! - anything else (a field changed, inserted, removed or appended inside a nested type): the
//!   channel is refused, naming the first field that differs.

use std::borrow::Cow;

use super::Topic;

/// One field of a flattened layout: its path (`action.set_storage`, `candidates[].probability`)
/// and its type as written (`float64[]`, `gridsentry_msgs/Candidate[]`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Leaf {
    pub path: String,
    pub ty: String,
}

/// How a channel's recorded schema reads with this version's definition.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum RecordedSchema {
    /// The layout is today's.
    Current,
    /// Today's layout without these top-level fields at its end.
    Older { missing: Vec<Leaf> },
}

/// A recorded schema this version cannot decode with.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error(
    "topic {topic} ({ros_type}): the log's schema differs from this version's: {detail}; its \
     messages are not decoded (read the log with the gridsentry version that wrote it)"
)]
pub struct SchemaMismatch {
    pub topic: String,
    pub ros_type: String,
    pub detail: String,
}

/// Compare `recorded` (a channel's schema text) with the definition of what `topic` carries.
pub fn check_recorded(topic: Topic, recorded: &str) -> Result<RecordedSchema, SchemaMismatch> {
    let today = topic.schema();
    if recorded == today {
        return Ok(RecordedSchema::Current);
    }
    let mismatch = |detail: String| SchemaMismatch {
        topic: topic.ros_name().to_string(),
        ros_type: topic.ros_type(),
        detail,
    };
    let ours = layout(&today).map_err(|e| mismatch(format!("this version's schema: {e}")))?;
    let theirs = layout(recorded).map_err(|e| mismatch(format!("the log's schema: {e}")))?;
    let shown = |l: &Leaf| format!("`{} {}`", l.ty, l.path);
    if let Some(k) = (0..theirs.len().min(ours.len())).find(|&k| theirs[k] != ours[k]) {
        return Err(mismatch(format!(
            "field {} is {} in the log, {} in this version",
            ours[k].path,
            shown(&theirs[k]),
            shown(&ours[k])
        )));
    }
    if let Some(extra) = theirs.get(ours.len()) {
        return Err(mismatch(format!(
            "the log has field {} after this version's last field",
            shown(extra)
        )));
    }
    let missing = ours[theirs.len()..].to_vec();
    if missing.is_empty() {
        return Ok(RecordedSchema::Current);
    }
    if let Some(l) = missing
        .iter()
        .find(|l| l.path.contains('.') || empty_value(&l.ty).is_none())
    {
        return Err(mismatch(format!(
            "the log's schema ends before field {}, which is not a top-level field with an \
             empty value (sequence, string or number) appended at the end",
            shown(l)
        )));
    }
    Ok(RecordedSchema::Older { missing })
}

impl RecordedSchema {
    /// `payload` (CDR header + body) completed to today's layout.
    pub fn complete<'a>(&self, payload: &'a [u8]) -> Cow<'a, [u8]> {
        let RecordedSchema::Older { missing } = self else {
            return Cow::Borrowed(payload);
        };
        if payload.len() < 4 {
            return Cow::Borrowed(payload);
        }
        let little = payload[1] == 0x01;
        let mut out = payload.to_vec();
        for leaf in missing {
            let Some(empty) = empty_value(&leaf.ty) else {
                continue;
            };
            // CDR aligns each primitive on its size, from the start of the body.
            let align = empty.align();
            while !(out.len() - 4).is_multiple_of(align) {
                out.push(0);
            }
            let length = |n: u32| {
                if little {
                    n.to_le_bytes()
                } else {
                    n.to_be_bytes()
                }
            };
            match empty {
                Empty::Zero(size) => out.extend(std::iter::repeat_n(0, size)),
                Empty::Sequence => out.extend_from_slice(&length(0)),
                // Length 1: the terminating NUL alone.
                Empty::String => {
                    out.extend_from_slice(&length(1));
                    out.push(0);
                }
            }
        }
        Cow::Owned(out)
    }
}

/// A field's empty value in CDR.
#[derive(Clone, Copy)]
enum Empty {
    /// A number of this size, 0.
    Zero(usize),
    /// A sequence of length 0.
    Sequence,
    /// The empty string.
    String,
}

impl Empty {
    fn align(self) -> usize {
        match self {
            Empty::Zero(size) => size,
            Empty::Sequence | Empty::String => 4,
        }
    }
}

/// The empty value of a field of type `ty`; `None` for the types without one here (nested
/// messages, fixed-size arrays).
fn empty_value(ty: &str) -> Option<Empty> {
    if ty.ends_with("[]") || (ty.contains("[<=") && ty.ends_with(']')) {
        return Some(Empty::Sequence);
    }
    if ty == "string" || ty.starts_with("string<=") {
        return Some(Empty::String);
    }
    let size = match ty {
        "bool" | "byte" | "char" | "int8" | "uint8" => 1,
        "int16" | "uint16" => 2,
        "int32" | "uint32" | "float32" => 4,
        "int64" | "uint64" | "float64" => 8,
        _ => return None,
    };
    Some(Empty::Zero(size))
}

/// The flattened layout of a `ros2msg` schema text: its first section's fields, nested types
/// (the later `MSG: pkg/Type` sections, or `builtin_interfaces/Time`) expanded.
pub fn layout(schema: &str) -> Result<Vec<Leaf>, String> {
    let separator = "=".repeat(80);
    let mut sections: Vec<(String, Vec<(String, String)>)> = Vec::new();
    let mut name = String::new();
    let mut fields = Vec::new();
    for (n, raw) in schema.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or_default().trim();
        if raw.trim() == separator {
            sections.push((std::mem::take(&mut name), std::mem::take(&mut fields)));
            continue;
        }
        if let Some(t) = line.strip_prefix("MSG:") {
            name = t.trim().to_string();
            continue;
        }
        if line.is_empty() {
            continue;
        }
        let mut words = line.split_whitespace();
        let (Some(ty), Some(field)) = (words.next(), words.next()) else {
            return Err(format!("line {}: {raw:?} is not `type name`", n + 1));
        };
        if field.contains('=') || words.next().is_some_and(|w| w.starts_with('=')) {
            continue; // a constant: not in the payload
        }
        fields.push((ty.to_string(), field.to_string()));
    }
    sections.push((name, fields));
    let mut out = Vec::new();
    expand(&sections, 0, "", &mut out, 0)?;
    Ok(out)
}

/// More fields than any message of the contract has by far: a schema that expands past it is
/// refused before it can make the reader allocate without bound (nested types multiply).
const MAX_LEAVES: usize = 4096;

fn expand(
    sections: &[(String, Vec<(String, String)>)],
    k: usize,
    prefix: &str,
    out: &mut Vec<Leaf>,
    depth: usize,
) -> Result<(), String> {
    if depth > 16 {
        return Err("nested types go more than 16 deep".into());
    }
    let package = |s: &str| s.split('/').next().unwrap_or_default().to_string();
    let own_package = sections
        .iter()
        .skip(1)
        .map(|(n, _)| package(n))
        .find(|p| p != "builtin_interfaces")
        .unwrap_or_default();
    for (ty, field) in &sections[k].1 {
        if out.len() >= MAX_LEAVES {
            return Err(format!(
                "the schema expands to more than {MAX_LEAVES} fields (nested types repeated)"
            ));
        }
        let path = format!("{prefix}{field}");
        let (base, array) = match ty.find('[') {
            Some(i) => (&ty[..i], &ty[i..]),
            None => (ty.as_str(), ""),
        };
        let nested = if base.contains('/') {
            Some(base.to_string())
        } else if base.starts_with(|c: char| c.is_ascii_uppercase()) {
            Some(format!("{own_package}/{base}"))
        } else {
            None
        };
        let Some(full) = nested else {
            out.push(Leaf {
                path,
                ty: ty.clone(),
            });
            continue;
        };
        let full = full.replace("/msg/", "/");
        let Some(j) = sections.iter().position(|(n, _)| *n == full) else {
            return Err(format!(
                "field {path}: type {full} is not defined in the schema"
            ));
        };
        if array.is_empty() {
            expand(sections, j, &format!("{path}."), out, depth + 1)?;
        } else {
            out.push(Leaf {
                path: path.clone(),
                ty: format!("{full}{array}"),
            });
            expand(sections, j, &format!("{path}[]."), out, depth + 1)?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Ten fields of the next type per level, nine levels: 10^9 fields if expanded in full.
    #[test]
    fn a_schema_whose_nested_types_multiply_is_refused_without_expanding_it() {
        let mut text = String::new();
        for level in 0..9 {
            if level > 0 {
                text.push_str(&format!(
                    "================================================================================\nMSG: gridsentry_msgs/L{level}\n"
                ));
            }
            for f in 0..10 {
                text.push_str(&format!("L{} f{f}\n", level + 1));
            }
        }
        text.push_str(
            "================================================================================\nMSG: gridsentry_msgs/L9\nfloat64 x\n",
        );
        let err = layout(&text).expect_err("a schema of 10^9 fields must be refused");
        assert!(err.contains("more than 4096 fields"), "{err}");
    }
}
