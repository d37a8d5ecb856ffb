//! How every number in a CSV file this crate writes is spelled: Rust's
//! `Display` for `f64`, the shortest decimal that reads back to the same
//! float, never an exponent, an integer-valued float without a decimal
//! point (`0`, `12`, `0.25`, `0.1`). Replay compares recorded cursors with
//! recomputed ones bit for bit, so a number must survive the trip through
//! text; one spelling everywhere keeps the files diffable.
//!
//! This module only formats; it reads nothing (any `f64` parser reads the
//! spelling back, `str::parse::<f64>` exactly).

use serde::Serializer;

/// The CSV spelling of `x`.
pub fn format(x: f64) -> String {
    x.to_string()
}

/// `#[serde(serialize_with = "number::ser")]` for an `f64` field.
pub fn ser<S: Serializer>(x: &f64, s: S) -> Result<S::Ok, S::Error> {
    s.collect_str(x)
}

/// `#[serde(serialize_with = "number::ser_opt")]` for an `Option<f64>`
/// field: empty when `None`.
pub fn ser_opt<S: Serializer>(x: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
    match x {
        Some(x) => s.collect_str(x),
        None => s.serialize_none(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_spelling_that_reads_back_exactly() {
        for (x, text) in [
            (0.0, "0"),
            (1.0, "1"),
            (-3.0, "-3"),
            (0.1, "0.1"),
            (0.25, "0.25"),
            (1.0 / 3.0, "0.3333333333333333"),
            (1e-7, "0.0000001"),
            (123456.789, "123456.789"),
        ] {
            assert_eq!(format(x), text);
            assert_eq!(text.parse::<f64>().unwrap().to_bits(), x.to_bits());
        }
        // The same spelling through serde and the csv crate (which would
        // write 0.0 and 1e-7 itself).
        #[derive(serde::Serialize)]
        struct Row {
            #[serde(serialize_with = "ser")]
            a: f64,
            #[serde(serialize_with = "ser_opt")]
            b: Option<f64>,
            #[serde(serialize_with = "ser_opt")]
            c: Option<f64>,
        }
        let mut w = csv::WriterBuilder::new()
            .has_headers(false)
            .from_writer(Vec::new());
        w.serialize(Row {
            a: 0.0,
            b: Some(1e-7),
            c: None,
        })
        .unwrap();
        assert_eq!(
            String::from_utf8(w.into_inner().unwrap()).unwrap(),
            "0,0.0000001,\n"
        );
    }
}
