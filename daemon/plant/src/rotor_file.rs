//! Reader for the rotor finite-element input file of the magnetic-bearing
//! audit program used by the thesis (see `config/rk4-rotor.txt`).
//!
//! The file is line oriented and written in US customary units:
//!
//! ```text
//! <title line 1>
//! <title line 2>
//! <number of stations N>
//! <one unexplained header number>
//! <four unexplained header numbers>
//! N station rows: 8 numbers, 4 flags (0/1), optional "quoted label"
//! <four unexplained trailer numbers>
//! <one unexplained trailer number>
//! ```
//!
//! Everything is converted to SI on the way in so that the rest of the plant
//! model never sees inches or pounds. The values whose meaning is not known
//! are kept verbatim (`*_raw` fields) rather than guessed at, so nothing in
//! the file is silently dropped.
//!
//! The parser never panics: every malformed input is reported as a
//! [`RotorFileError::Parse`] with a 1-based line and character column, so a
//! user can jump straight to the offending field.

use std::path::{Path, PathBuf};

use thiserror::Error;

/// Metres per inch (exact by the 1959 international yard and pound agreement).
pub const METERS_PER_INCH: f64 = 0.0254;

/// Kilograms per pound mass (exact by the 1959 international agreement).
pub const KG_PER_POUND: f64 = 0.45359237;

/// Pascals per psi (pound-force per square inch):
/// 4.4482216152605 N / (0.0254 m)², i.e. standard gravity times the pound
/// mass over a square inch.
pub const PASCALS_PER_PSI: f64 = 6894.757293168361;

/// Pascals per Mpsi (10⁶ psi), the unit of the Young's modulus column.
pub const PASCALS_PER_MPSI: f64 = 1e6 * PASCALS_PER_PSI;

/// kg·m² per lb·in², the unit of the two added-inertia columns.
pub const KG_M2_PER_LB_IN2: f64 = KG_PER_POUND * METERS_PER_INCH * METERS_PER_INCH;

/// kg/m³ per lb/in³, the unit of the density column.
pub const KG_PER_M3_PER_LB_PER_IN3: f64 =
    KG_PER_POUND / (METERS_PER_INCH * METERS_PER_INCH * METERS_PER_INCH);

/// A rotor model read from a rotor file, converted to SI units.
#[derive(Debug, Clone, PartialEq)]
pub struct RotorSpec {
    /// Name the file was read from (a path or a descriptive name such as
    /// `<built-in rk4-rotor.txt>`), kept for later diagnostics.
    pub source: String,
    /// The two free-text title lines, with trailing whitespace removed.
    pub title: [String; 2],
    /// Unexplained header value on line 4 (e.g. `5`). Its meaning in the
    /// audit program is unknown (possibly a mode count), so it is kept raw.
    pub header_mode_count_raw: f64,
    /// Unexplained header values on line 5 (e.g. `-1 -3 2 0.`). Their meaning
    /// is unknown, so they are kept raw.
    pub header_raw: [f64; 4],
    /// The stations in file order; never empty.
    pub stations: Vec<Station>,
    /// Unexplained trailer values on the line after the stations
    /// (e.g. `10 0. 200000. 100.`). Their meaning is unknown, so they are
    /// kept raw.
    pub trailer_raw: [f64; 4],
    /// Unexplained value on the last line (e.g. `0.0`), kept raw.
    pub trailer_last_raw: f64,
}

/// One station (node) of the rotor and the shaft element that starts at it.
#[derive(Debug, Clone, PartialEq)]
pub struct Station {
    /// 1-based station number (row order in the file).
    pub number: usize,
    /// 1-based line of the file the station was read from.
    pub line: usize,
    /// Lumped mass added at the station, kg.
    pub added_mass_kg: f64,
    /// Length of the shaft element from this station to the next, m;
    /// 0 on the last station, > 0 on all others.
    pub element_length_m: f64,
    /// Outer diameter of the shaft element, m (> 0).
    pub outer_diameter_m: f64,
    /// Inner (bore) diameter of the shaft element, m (0 ≤ inner < outer).
    pub inner_diameter_m: f64,
    /// Polar moment of inertia Ip added at the station, kg·m².
    pub added_polar_inertia_kg_m2: f64,
    /// Transverse moment of inertia It added at the station, kg·m².
    pub added_transverse_inertia_kg_m2: f64,
    /// Young's modulus of the shaft element, Pa (> 0).
    pub youngs_modulus_pa: f64,
    /// Density of the shaft element, kg/m³ (> 0).
    pub density_kg_per_m3: f64,
    /// The station is a force input point.
    pub is_force_input: bool,
    /// The station is an output (sensor) point.
    pub is_sensor_output: bool,
    /// Optional label from the quoted text at the end of the row.
    pub label: Option<String>,
}

impl RotorSpec {
    /// The first station whose label is exactly `label`.
    pub fn station_by_label(&self, label: &str) -> Option<&Station> {
        self.stations
            .iter()
            .find(|station| station.label.as_deref() == Some(label))
    }

    /// Axial length of the rotor, m: the sum of all element lengths.
    pub fn total_length_m(&self) -> f64 {
        self.stations.iter().map(|s| s.element_length_m).sum()
    }
}

/// Failure to load or parse a rotor file.
#[derive(Debug, Error)]
pub enum RotorFileError {
    /// The file could not be read (missing, unreadable or not UTF-8).
    #[error("cannot read rotor file {}: {source}", path.display())]
    Io {
        /// The path that was being read.
        path: PathBuf,
        /// The underlying I/O error.
        source: std::io::Error,
    },
    /// The text is not a valid rotor file.
    #[error("{source_name}:{line}:{column}: {kind}")]
    Parse {
        /// Name of the text being parsed (path or descriptive name).
        source_name: String,
        /// 1-based line of the problem.
        line: usize,
        /// 1-based character column where the offending field starts, or
        /// just past the last field when something is missing.
        column: usize,
        /// What is wrong.
        kind: ParseErrorKind,
    },
}

/// What is wrong with a rotor file; the location is in [`RotorFileError::Parse`].
///
/// Values in the messages are in the file's own units, which the field
/// names state, so they can be compared directly with the file.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ParseErrorKind {
    /// The file ended before a required line.
    #[error("unexpected end of file: expected {expected}")]
    MissingLine {
        /// Description of the missing line.
        expected: &'static str,
    },
    /// The file ended before all declared station rows were read.
    #[error(
        "unexpected end of file: expected station row {index} of {declared} \
         (line 3 declares {declared} stations)"
    )]
    MissingStation {
        /// 1-based number of the first missing station.
        index: usize,
        /// Number of stations declared on line 3.
        declared: usize,
    },
    /// Another station row appears where the trailer line is expected.
    #[error(
        "expected the trailer line with 4 numbers, found another station row \
         (line 3 declares only {declared} stations)"
    )]
    ExtraStationRow {
        /// Number of stations declared on line 3.
        declared: usize,
    },
    /// A field is not a number.
    #[error("{field}: expected a number, found `{found}`")]
    NotANumber {
        /// Human-readable field name with units.
        field: &'static str,
        /// The offending text.
        found: String,
    },
    /// A field is NaN or infinite (or overflows to infinity).
    #[error("{field}: expected a finite number, found `{found}`")]
    NotFinite {
        /// Human-readable field name with units.
        field: &'static str,
        /// The offending text.
        found: String,
    },
    /// A field that must be a non-negative integer is not one.
    #[error("{field}: expected a non-negative integer such as `30`, found `{found}`")]
    NotAnInteger {
        /// Human-readable field name.
        field: &'static str,
        /// The offending text.
        found: String,
    },
    /// Line 3 declares zero stations.
    #[error("number of stations: expected at least 1, found 0")]
    ZeroStations,
    /// Line 3 declares more stations than [`MAX_STATIONS`].
    #[error(
        "number of stations: expected at most {max} (the FE matrices are dense: 4 DOF per \
         station, so {max} stations are 4000 × 4000 matrices of 128 MB each), found {found}"
    )]
    TooManyStations {
        /// The declared count.
        found: usize,
        /// [`MAX_STATIONS`].
        max: usize,
    },
    /// A value is outside its physically meaningful range.
    #[error("{field}: {} is out of range: {expected}", crate::bounds::value_text(*value))]
    OutOfRange {
        /// Human-readable field name with units.
        field: &'static str,
        /// The value, in the file's units.
        value: f64,
        /// The range and the reason for it.
        expected: String,
    },
    /// A line has fewer fields than its record needs.
    #[error("{record}: expected {expected} fields, found {found}")]
    TooFewColumns {
        /// Which record the line is.
        record: &'static str,
        /// Number of fields required.
        expected: usize,
        /// Number of fields present.
        found: usize,
    },
    /// A field that must be strictly positive is zero or negative.
    #[error("{field}: expected a value > 0, found {value}")]
    NonPositive {
        /// Human-readable field name with units.
        field: &'static str,
        /// The value, in the file's units.
        value: f64,
    },
    /// A field that must be non-negative is negative.
    #[error("{field}: expected a value >= 0, found {value}")]
    Negative {
        /// Human-readable field name with units.
        field: &'static str,
        /// The value, in the file's units.
        value: f64,
    },
    /// The bore is not smaller than the outer diameter.
    #[error(
        "inner diameter (in): expected a value below the outer diameter {outer}, found {inner}"
    )]
    InnerNotBelowOuter {
        /// Inner diameter, in.
        inner: f64,
        /// Outer diameter, in.
        outer: f64,
    },
    /// A flag is not `0` or `1`.
    #[error("{field}: expected 0 or 1, found `{found}`")]
    BadFlag {
        /// Human-readable flag name.
        field: &'static str,
        /// The offending text.
        found: String,
    },
    /// The last station has a non-zero element length, but no element
    /// starts at the last station.
    #[error(
        "element length (in): expected 0 on the last station (it starts no shaft element), \
         found {value}"
    )]
    LastElementLengthNonZero {
        /// The value, in.
        value: f64,
    },
    /// A label's opening `"` has no closing `"` on the same line.
    #[error("label: expected a closing `\"` on the same line")]
    UnterminatedLabel,
    /// Unexpected text after the last field of a record.
    #[error("expected {expected}, found `{found}`")]
    TrailingGarbage {
        /// What was expected instead.
        expected: &'static str,
        /// The unexpected text (the rest of the line).
        found: String,
    },
}

/// Parses the text of a rotor file; `source` names it in error messages.
pub fn parse_rotor_file(text: &str, source: &str) -> Result<RotorSpec, RotorFileError> {
    parse_spec(text, source).map_err(|fault| RotorFileError::Parse {
        source_name: source.to_string(),
        line: fault.line,
        column: fault.column,
        kind: fault.kind,
    })
}

/// Reads and parses a rotor file; the path's display form names it in errors.
pub fn load_rotor_file(path: &Path) -> Result<RotorSpec, RotorFileError> {
    let text = crate::bounded_read::read_text(path, crate::bounded_read::MAX_ROTOR_FILE_BYTES)
        .map_err(|source| RotorFileError::Io {
            path: path.to_path_buf(),
            source,
        })?;
    parse_rotor_file(&text, &path.display().to_string())
}

// Field names used in messages; they carry the file's units so a reported
// value can be checked against the file without conversion.
const ADDED_MASS: &str = "added mass (lb)";
const ELEMENT_LENGTH: &str = "element length (in)";
const OUTER_DIAMETER: &str = "outer diameter (in)";
const INNER_DIAMETER: &str = "inner diameter (in)";
const POLAR_INERTIA: &str = "added polar moment of inertia Ip (lb·in²)";
const TRANSVERSE_INERTIA: &str = "added transverse moment of inertia It (lb·in²)";
const YOUNGS_MODULUS: &str = "Young's modulus (Mpsi)";
const DENSITY: &str = "density (lb/in³)";
const FORCE_INPUT_FLAG: &str = "force-input flag";
const SENSOR_OUTPUT_FLAG: &str = "sensor-output flag";
const UNUSED_FLAG_11: &str = "unused flag (column 11)";
const UNUSED_FLAG_12: &str = "unused flag (column 12)";
const STATION_COUNT: &str = "number of stations";
const HEADER_LINE_4: &str = "header value (line 4)";
const HEADER_LINE_5: &str = "header value (line 5)";
const TRAILER: &str = "trailer value";
const TRAILER_LAST: &str = "last trailer value";

/// Most stations a rotor file may declare. The FE model is assembled in dense matrices, 4 DOF
/// per station (two planes, a translation and a rotation each): 1000 stations are 4000 × 4000
/// matrices of 128 MB each and an O(n³) eigen-analysis of minutes; the thesis rotor has 30.
pub const MAX_STATIONS: usize = 1000;

/// Physical ranges of the station columns, in the file's units (US customary), each with why.
mod station_bounds {
    use crate::bounds::Bounds;
    pub const ADDED_MASS: Bounds =
        Bounds::closed(0.0, 1e4, "lb: a lumped mass up to 4.5 t, a large impeller");
    pub const ELEMENT_LENGTH: Bounds =
        Bounds::above(0.0, 1000.0, "in: one shaft element, up to 25 m");
    pub const OUTER_DIAMETER: Bounds = Bounds::above(0.0, 100.0, "in: a shaft up to 2.5 m across");
    pub const INERTIA: Bounds = Bounds::closed(
        0.0,
        1e8,
        "lb·in²: an added disk up to 29 000 kg·m², a large turbine wheel",
    );
    pub const YOUNGS_MODULUS: Bounds = Bounds::closed(
        1e-4,
        200.0,
        "Mpsi: from rubber (1e-4) to above tungsten carbide (100); steel is 30",
    );
    pub const DENSITY: Bounds = Bounds::closed(
        1e-3,
        1.0,
        "lb/in³: from balsa (0.004) to above osmium (0.82); steel is 0.28",
    );
}

/// Fields of a station row before the optional label.
const STATION_FIELDS: usize = 12;
/// Leading numeric columns of a station row; a line with at least this many
/// fields where the trailer is expected is taken for a surplus station row.
const STATION_NUMERIC_COLUMNS: usize = 8;

/// A parse error before the source name is attached.
#[derive(Debug)]
struct Fault {
    line: usize,
    column: usize,
    kind: ParseErrorKind,
}

/// The whole-file grammar: titles, header, stations, trailer, end.
fn parse_spec(text: &str, source: &str) -> Result<RotorSpec, Fault> {
    let mut lines = LineCursor::new(text);
    let title = [lines.title("title line 1")?, lines.title("title line 2")?];
    let declared = parse_station_count(&lines.record("line 3: the number of stations")?)?;
    let [header_mode_count_raw] = lines
        .record("line 4: one header number")?
        .numbers(HEADER_LINE_4, "line 4 (one header number)")?;
    let header_raw = lines
        .record("line 5: four header numbers")?
        .numbers(HEADER_LINE_5, "line 5 (four header numbers)")?;
    let stations = parse_stations(&mut lines, declared)?;
    let trailer_raw = parse_trailer(&mut lines, declared)?;
    let [trailer_last_raw] = lines
        .record("the last trailer line with 1 number")?
        .numbers(TRAILER_LAST, "last trailer line (1 number)")?;
    lines.expect_end()?;
    Ok(RotorSpec {
        source: source.to_string(),
        title,
        header_mode_count_raw,
        header_raw,
        stations,
        trailer_raw,
        trailer_last_raw,
    })
}

/// Line 3: a positive integer.
fn parse_station_count(record: &Record<'_>) -> Result<usize, Fault> {
    let [field] = record.fields::<1>("line 3 (number of stations)", "end of line")?;
    record.without_label("end of line")?;
    let kind = match field.text.parse::<usize>() {
        Ok(0) => ParseErrorKind::ZeroStations,
        Ok(count) if count > MAX_STATIONS => ParseErrorKind::TooManyStations {
            found: count,
            max: MAX_STATIONS,
        },
        Ok(count) => return Ok(count),
        Err(_) => match field.text.parse::<f64>() {
            Ok(value) if value.is_finite() => ParseErrorKind::NotAnInteger {
                field: STATION_COUNT,
                found: field.text.to_string(),
            },
            Ok(_) => ParseErrorKind::NotFinite {
                field: STATION_COUNT,
                found: field.text.to_string(),
            },
            Err(_) => ParseErrorKind::NotANumber {
                field: STATION_COUNT,
                found: field.text.to_string(),
            },
        },
    };
    Err(record.fault_at(field, kind))
}

/// Exactly `declared` station rows; running out of lines is reported as the
/// first missing station so the user sees how far short the file is.
fn parse_stations(lines: &mut LineCursor<'_>, declared: usize) -> Result<Vec<Station>, Fault> {
    let mut stations = Vec::new();
    for number in 1..=declared {
        let Some(line) = lines.next_line() else {
            return Err(lines.eof_fault(ParseErrorKind::MissingStation {
                index: number,
                declared,
            }));
        };
        let record = Record::split(line)?;
        stations.push(parse_station(&record, number, number == declared)?);
    }
    Ok(stations)
}

/// One station row: 8 numbers, 4 flags, optional label, checked in column
/// order so the first offending field is the one reported.
fn parse_station(record: &Record<'_>, number: usize, is_last: bool) -> Result<Station, Fault> {
    let [mass, length, outer, inner, ip, it, modulus, density, input, output, unused_11, unused_12] =
        record.fields::<STATION_FIELDS>(
            "station row (8 numbers and 4 flags)",
            "end of line or a quoted label after the 4 flags",
        )?;
    use station_bounds as b;
    let added_mass = record.within(
        mass,
        record.non_negative(mass, ADDED_MASS)?,
        ADDED_MASS,
        b::ADDED_MASS,
    )?;
    let element_length = record.element_length(length, is_last)?;
    if !is_last {
        record.within(length, element_length, ELEMENT_LENGTH, b::ELEMENT_LENGTH)?;
    }
    let outer_diameter = record.within(
        outer,
        record.positive(outer, OUTER_DIAMETER)?,
        OUTER_DIAMETER,
        b::OUTER_DIAMETER,
    )?;
    let inner_diameter = record.non_negative(inner, INNER_DIAMETER)?;
    if inner_diameter >= outer_diameter {
        return Err(record.fault_at(
            inner,
            ParseErrorKind::InnerNotBelowOuter {
                inner: inner_diameter,
                outer: outer_diameter,
            },
        ));
    }
    let polar_inertia = record.within(
        ip,
        record.non_negative(ip, POLAR_INERTIA)?,
        POLAR_INERTIA,
        b::INERTIA,
    )?;
    let transverse_inertia = record.within(
        it,
        record.non_negative(it, TRANSVERSE_INERTIA)?,
        TRANSVERSE_INERTIA,
        b::INERTIA,
    )?;
    let youngs_modulus = record.within(
        modulus,
        record.positive(modulus, YOUNGS_MODULUS)?,
        YOUNGS_MODULUS,
        b::YOUNGS_MODULUS,
    )?;
    let density_value = record.within(
        density,
        record.positive(density, DENSITY)?,
        DENSITY,
        b::DENSITY,
    )?;
    let is_force_input = record.flag(input, FORCE_INPUT_FLAG)?;
    let is_sensor_output = record.flag(output, SENSOR_OUTPUT_FLAG)?;
    record.flag(unused_11, UNUSED_FLAG_11)?;
    record.flag(unused_12, UNUSED_FLAG_12)?;
    Ok(Station {
        number,
        line: record.line,
        added_mass_kg: added_mass * KG_PER_POUND,
        element_length_m: element_length * METERS_PER_INCH,
        outer_diameter_m: outer_diameter * METERS_PER_INCH,
        inner_diameter_m: inner_diameter * METERS_PER_INCH,
        added_polar_inertia_kg_m2: polar_inertia * KG_M2_PER_LB_IN2,
        added_transverse_inertia_kg_m2: transverse_inertia * KG_M2_PER_LB_IN2,
        youngs_modulus_pa: youngs_modulus * PASCALS_PER_MPSI,
        density_kg_per_m3: density_value * KG_PER_M3_PER_LB_PER_IN3,
        is_force_input,
        is_sensor_output,
        label: record.label.map(|label| label.text.to_string()),
    })
}

/// The 4-number trailer line. A station-shaped line here means the file has
/// more rows than line 3 declares, which is the more useful diagnosis than
/// "too many numbers on the trailer line".
fn parse_trailer(lines: &mut LineCursor<'_>, declared: usize) -> Result<[f64; 4], Fault> {
    let record = lines.record("the trailer line with 4 numbers")?;
    if record.fields.len() >= STATION_NUMERIC_COLUMNS {
        if let Some(first) = record.fields.first() {
            return Err(record.fault_at(first, ParseErrorKind::ExtraStationRow { declared }));
        }
    }
    record.numbers(TRAILER, "trailer line (4 numbers)")
}

/// Walks the lines of the text, ignoring trailing blank lines so that a file
/// ending in empty lines is accepted and "end of file" points just after the
/// last meaningful line.
struct LineCursor<'a> {
    lines: Vec<&'a str>,
    next: usize,
}

/// One line of the text with its 1-based number.
#[derive(Debug, Clone, Copy)]
struct Line<'a> {
    number: usize,
    text: &'a str,
}

impl<'a> LineCursor<'a> {
    fn new(text: &'a str) -> Self {
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let mut lines: Vec<&str> = text.lines().collect();
        while lines.last().is_some_and(|line| line.trim().is_empty()) {
            lines.pop();
        }
        Self { lines, next: 0 }
    }

    fn next_line(&mut self) -> Option<Line<'a>> {
        let text = self.lines.get(self.next).copied()?;
        self.next += 1;
        Some(Line {
            number: self.next,
            text,
        })
    }

    /// Where a missing line would have been: column 1 of the line after the
    /// last meaningful one.
    fn eof_fault(&self, kind: ParseErrorKind) -> Fault {
        Fault {
            line: self.lines.len() + 1,
            column: 1,
            kind,
        }
    }

    fn require(&mut self, expected: &'static str) -> Result<Line<'a>, Fault> {
        self.next_line()
            .ok_or_else(|| self.eof_fault(ParseErrorKind::MissingLine { expected }))
    }

    fn title(&mut self, expected: &'static str) -> Result<String, Fault> {
        Ok(self.require(expected)?.text.trim_end().to_string())
    }

    fn record(&mut self, expected: &'static str) -> Result<Record<'a>, Fault> {
        Record::split(self.require(expected)?)
    }

    /// Only blank lines may follow the last trailer line.
    fn expect_end(&mut self) -> Result<(), Fault> {
        while let Some(line) = self.next_line() {
            if let Some(start) = next_non_whitespace(line.text, 0) {
                return Err(Fault {
                    line: line.number,
                    column: char_column(line.text, start),
                    kind: ParseErrorKind::TrailingGarbage {
                        expected: "end of file after the last trailer line",
                        found: line.text[start..].trim_end().to_string(),
                    },
                });
            }
        }
        Ok(())
    }
}

/// A whitespace-separated field and its byte offset in the line.
#[derive(Debug, Clone, Copy)]
struct Field<'a> {
    text: &'a str,
    start: usize,
}

/// A line split into unquoted fields and an optional final quoted label.
#[derive(Debug)]
struct Record<'a> {
    line: usize,
    text: &'a str,
    fields: Vec<Field<'a>>,
    /// The label's text without quotes; `start` is the opening quote.
    label: Option<Field<'a>>,
}

impl<'a> Record<'a> {
    /// Splits at whitespace; a field starting with `"` opens the label, which
    /// runs to the next `"` and must end the line.
    fn split(line: Line<'a>) -> Result<Self, Fault> {
        let text = line.text;
        let mut record = Record {
            line: line.number,
            text,
            fields: Vec::new(),
            label: None,
        };
        let mut position = 0;
        while let Some(start) = next_non_whitespace(text, position) {
            if text[start..].starts_with('"') {
                record.label = Some(record.split_label(start)?);
                break;
            }
            let end = text[start..]
                .find(char::is_whitespace)
                .map_or(text.len(), |length| start + length);
            record.fields.push(Field {
                text: &text[start..end],
                start,
            });
            position = end;
        }
        Ok(record)
    }

    /// The label opened by the quote at byte `quote`; only whitespace may
    /// follow its closing quote.
    fn split_label(&self, quote: usize) -> Result<Field<'a>, Fault> {
        let body = quote + '"'.len_utf8();
        let Some(length) = self.text[body..].find('"') else {
            return Err(self.fault_at_byte(quote, ParseErrorKind::UnterminatedLabel));
        };
        let after = body + length + '"'.len_utf8();
        if let Some(extra) = next_non_whitespace(self.text, after) {
            return Err(self.garbage_from(extra, "end of line after the quoted label"));
        }
        Ok(Field {
            text: &self.text[body..body + length],
            start: quote,
        })
    }

    /// Exactly `N` unquoted fields (a label may follow; see [`Self::without_label`]).
    fn fields<const N: usize>(
        &self,
        record: &'static str,
        expected_after: &'static str,
    ) -> Result<&[Field<'a>; N], Fault> {
        if let Some(extra) = self.fields.get(N) {
            return Err(self.garbage_from(extra.start, expected_after));
        }
        let Ok(fields) = <&[Field<'a>; N]>::try_from(self.fields.as_slice()) else {
            return Err(self.fault_at_byte(
                self.missing_position(),
                ParseErrorKind::TooFewColumns {
                    record,
                    expected: N,
                    found: self.fields.len(),
                },
            ));
        };
        Ok(fields)
    }

    /// Only station rows carry a label; elsewhere a quoted text is garbage.
    fn without_label(&self, expected_after: &'static str) -> Result<(), Fault> {
        match self.label {
            Some(label) => Err(self.garbage_from(label.start, expected_after)),
            None => Ok(()),
        }
    }

    /// Exactly `N` finite numbers and nothing else.
    fn numbers<const N: usize>(
        &self,
        field: &'static str,
        record: &'static str,
    ) -> Result<[f64; N], Fault> {
        let fields = self.fields::<N>(record, "end of line")?;
        self.without_label("end of line")?;
        let mut values = [0.0; N];
        for (value, text) in values.iter_mut().zip(fields) {
            *value = self.number(text, field)?;
        }
        Ok(values)
    }

    /// A finite number; Rust's float syntax covers the file's `0.`, `30`,
    /// `-3`, `1e5` forms, and NaN/infinity are rejected because no physical
    /// quantity here can take them.
    fn number(&self, field: &Field<'_>, name: &'static str) -> Result<f64, Fault> {
        let kind = match field.text.parse::<f64>() {
            Ok(value) if value.is_finite() => return Ok(value),
            Ok(_) => ParseErrorKind::NotFinite {
                field: name,
                found: field.text.to_string(),
            },
            Err(_) => ParseErrorKind::NotANumber {
                field: name,
                found: field.text.to_string(),
            },
        };
        Err(self.fault_at(field, kind))
    }

    /// `value` (already sign-checked) within its physical range.
    fn within(
        &self,
        field: &Field<'_>,
        value: f64,
        name: &'static str,
        bounds: crate::bounds::Bounds,
    ) -> Result<f64, Fault> {
        match bounds.check(value) {
            Ok(()) => Ok(value),
            Err(expected) => Err(self.fault_at(
                field,
                ParseErrorKind::OutOfRange {
                    field: name,
                    value,
                    expected,
                },
            )),
        }
    }

    fn non_negative(&self, field: &Field<'_>, name: &'static str) -> Result<f64, Fault> {
        let value = self.number(field, name)?;
        if value >= 0.0 {
            Ok(value)
        } else {
            Err(self.fault_at(field, ParseErrorKind::Negative { field: name, value }))
        }
    }

    fn positive(&self, field: &Field<'_>, name: &'static str) -> Result<f64, Fault> {
        let value = self.number(field, name)?;
        if value > 0.0 {
            Ok(value)
        } else {
            Err(self.fault_at(field, ParseErrorKind::NonPositive { field: name, value }))
        }
    }

    /// Column 2: every station but the last starts an element of positive
    /// length; the last starts none, so anything but 0 there is a mistake
    /// (probably a missing or misplaced row).
    fn element_length(&self, field: &Field<'_>, is_last: bool) -> Result<f64, Fault> {
        if !is_last {
            return self.positive(field, ELEMENT_LENGTH);
        }
        let value = self.number(field, ELEMENT_LENGTH)?;
        if value == 0.0 {
            Ok(value)
        } else {
            Err(self.fault_at(field, ParseErrorKind::LastElementLengthNonZero { value }))
        }
    }

    fn flag(&self, field: &Field<'_>, name: &'static str) -> Result<bool, Fault> {
        match field.text.parse::<u8>() {
            Ok(0) => Ok(false),
            Ok(1) => Ok(true),
            _ => Err(self.fault_at(
                field,
                ParseErrorKind::BadFlag {
                    field: name,
                    found: field.text.to_string(),
                },
            )),
        }
    }

    /// Where a missing field would start: at the label if there is one
    /// (fields must precede it), else just past the last non-blank character.
    fn missing_position(&self) -> usize {
        self.label
            .map_or(self.text.trim_end().len(), |label| label.start)
    }

    fn garbage_from(&self, start: usize, expected: &'static str) -> Fault {
        self.fault_at_byte(
            start,
            ParseErrorKind::TrailingGarbage {
                expected,
                found: self.text[start..].trim_end().to_string(),
            },
        )
    }

    fn fault_at(&self, field: &Field<'_>, kind: ParseErrorKind) -> Fault {
        self.fault_at_byte(field.start, kind)
    }

    fn fault_at_byte(&self, byte: usize, kind: ParseErrorKind) -> Fault {
        Fault {
            line: self.line,
            column: char_column(self.text, byte),
            kind,
        }
    }
}

/// Byte offset of the first non-whitespace character at or after `from`.
fn next_non_whitespace(text: &str, from: usize) -> Option<usize> {
    text.get(from..)?
        .char_indices()
        .find(|(_, c)| !c.is_whitespace())
        .map(|(offset, _)| from + offset)
}

/// 1-based character column of byte offset `byte` (a tab counts as one
/// character, as editors report columns in characters rather than bytes).
fn char_column(text: &str, byte: usize) -> usize {
    text.get(..byte).map_or(0, |prefix| prefix.chars().count()) + 1
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const REFERENCE: &str = include_str!("../../../config/rk4-rotor.txt");
    const SOURCE: &str = "test-rotor.txt";

    /// A minimal valid 2-station file; station rows are lines 6 and 7,
    /// trailer lines 8 and 9.
    const TOY: &str = "toy\nrotor\n2\n5\n-1 -3 2 0.\n\
        0. 1.0 0.5 0. 0. 0. 30 0.287 1 1 0 0 \"a\"\n\
        0. 0.0 0.5 0. 0. 0. 30 0.287 0 0 0 0\n\
        10 0. 200000. 100.\n0.0\n";

    fn reference() -> RotorSpec {
        parse_rotor_file(REFERENCE, SOURCE).expect("reference file parses")
    }

    /// Replaces the `index`-th (0-based) whitespace-separated field of the
    /// 1-based line `line` of `text`.
    fn corrupt(text: &str, line: usize, index: usize, replacement: &str) -> String {
        let lines: Vec<String> = text
            .lines()
            .enumerate()
            .map(|(i, original)| {
                if i + 1 != line {
                    return original.to_string();
                }
                let mut start = next_non_whitespace(original, 0).expect("field exists");
                for _ in 0..index {
                    let end = start
                        + original[start..]
                            .find(char::is_whitespace)
                            .expect("more fields");
                    start = next_non_whitespace(original, end).expect("field exists");
                }
                let end = original[start..]
                    .find(char::is_whitespace)
                    .map_or(original.len(), |n| start + n);
                format!("{}{}{}", &original[..start], replacement, &original[end..])
            })
            .collect();
        lines.join("\n") + "\n"
    }

    /// Replaces the whole 1-based line `line` of `text`.
    fn replace_line(text: &str, line: usize, replacement: &str) -> String {
        let lines: Vec<&str> = text
            .lines()
            .enumerate()
            .map(|(i, l)| if i + 1 == line { replacement } else { l })
            .collect();
        lines.join("\n") + "\n"
    }

    /// The first `count` lines of `text`.
    fn first_lines(text: &str, count: usize) -> String {
        text.lines().take(count).map(|l| format!("{l}\n")).collect()
    }

    /// Parses `text` expecting a parse error; checks the Display form and
    /// returns (line, column, kind).
    fn parse_err(text: &str) -> (usize, usize, ParseErrorKind) {
        match parse_rotor_file(text, SOURCE) {
            Err(error @ RotorFileError::Parse { .. }) => {
                let message = error.to_string();
                let RotorFileError::Parse {
                    source_name,
                    line,
                    column,
                    kind,
                } = error
                else {
                    unreachable!()
                };
                assert_eq!(source_name, SOURCE);
                let prefix = format!("{SOURCE}:{line}:{column}: ");
                assert!(message.starts_with(&prefix), "{message}");
                assert!(message.ends_with(&kind.to_string()), "{message}");
                (line, column, kind)
            }
            other => panic!("expected a parse error, got {other:?}"),
        }
    }

    fn assert_close(actual: f64, expected: f64, relative: f64) {
        assert!(
            (actual - expected).abs() <= relative * expected.abs(),
            "{actual} vs {expected}"
        );
    }

    // ---- the reference file -------------------------------------------

    #[test]
    fn reference_file_has_30_stations_and_labels() {
        let spec = reference();
        assert_eq!(spec.source, SOURCE);
        assert_eq!(spec.stations.len(), 30);
        for (i, station) in spec.stations.iter().enumerate() {
            assert_eq!(station.number, i + 1);
            assert_eq!(station.line, i + 6);
        }
        let labelled: Vec<(usize, &str)> = spec
            .stations
            .iter()
            .filter_map(|s| s.label.as_deref().map(|l| (s.number, l)))
            .collect();
        assert_eq!(
            labelled,
            [
                (2, "bushing"),
                (14, "disk"),
                (26, "MB sensor"),
                (27, "center of mass"),
                (28, "center force"),
            ]
        );
        assert_eq!(spec.station_by_label("disk").map(|s| s.number), Some(14));
        assert_eq!(spec.station_by_label("nope"), None);
    }

    #[test]
    fn reference_file_values_in_si() {
        let spec = reference();
        let disk = &spec.stations[13];
        assert_close(disk.added_mass_kg, 1.8301 * 0.45359237, 1e-12);
        assert_close(
            disk.added_polar_inertia_kg_m2,
            2.0589 * 0.45359237 * 0.0254 * 0.0254,
            1e-12,
        );
        assert!((spec.total_length_m() - 0.552069).abs() <= 1e-9);
        assert!((spec.total_length_m() - 21.735 * 0.0254).abs() <= 1e-9);
        assert_close(
            spec.stations[27].youngs_modulus_pa,
            70e6 * 6894.757293168361,
            1e-12,
        );
        assert_close(
            spec.stations[0].youngs_modulus_pa,
            30e6 * 6894.757293168361,
            1e-12,
        );
        assert_close(
            spec.stations[0].density_kg_per_m3,
            0.287 * 0.45359237 / 0.0254f64.powi(3),
            1e-12,
        );
        assert_close(spec.stations[0].outer_diameter_m, 0.394 * 0.0254, 1e-12);
        assert_eq!(spec.stations[0].inner_diameter_m, 0.0);
        assert_eq!(spec.stations[29].element_length_m, 0.0);
    }

    #[test]
    fn reference_file_flags() {
        let spec = reference();
        let bushing = &spec.stations[1];
        assert!(bushing.is_force_input && bushing.is_sensor_output);
        let first = &spec.stations[0];
        assert!(!first.is_force_input && !first.is_sensor_output);
        let sensor = &spec.stations[25];
        assert!(!sensor.is_force_input && sensor.is_sensor_output);
        let inputs: Vec<usize> = spec
            .stations
            .iter()
            .filter(|s| s.is_force_input)
            .map(|s| s.number)
            .collect();
        assert_eq!(inputs, [2, 14, 28]);
    }

    #[test]
    fn reference_file_raw_header_and_trailer() {
        let spec = reference();
        assert_eq!(spec.title, ["Cleveland State University", "yunlu"]);
        assert_eq!(spec.header_mode_count_raw, 5.0);
        assert_eq!(spec.header_raw, [-1.0, -3.0, 2.0, 0.0]);
        assert_eq!(spec.trailer_raw, [10.0, 0.0, 200000.0, 100.0]);
        assert_eq!(spec.trailer_last_raw, 0.0);
    }

    #[test]
    fn unit_constants_are_consistent() {
        let pound_force_newton = 0.45359237 * 9.80665;
        assert_close(
            PASCALS_PER_PSI,
            pound_force_newton / (0.0254 * 0.0254),
            1e-15,
        );
        assert_close(PASCALS_PER_MPSI, 6.894757293168361e9, 1e-15);
    }

    #[test]
    fn rust_float_syntax_accepts_file_number_forms() {
        for (text, value) in [("0.", 0.0), ("30", 30.0), ("0.287", 0.287), ("-3", -3.0)] {
            assert_eq!(text.parse::<f64>(), Ok(value));
        }
        assert_eq!("1e5".parse::<f64>(), Ok(1e5));
        let spec = parse_rotor_file(&corrupt(TOY, 6, 6, "3e1"), SOURCE).expect("parses");
        assert_eq!(spec.stations[0].youngs_modulus_pa, 30.0 * PASCALS_PER_MPSI);
    }

    #[test]
    fn toy_file_parses() {
        let spec = parse_rotor_file(TOY, SOURCE).expect("toy parses");
        assert_eq!(spec.title, ["toy", "rotor"]);
        assert_eq!(spec.stations.len(), 2);
        assert_eq!(spec.stations[0].label.as_deref(), Some("a"));
        assert_eq!(spec.stations[1].label, None);
        assert_close(spec.total_length_m(), 0.0254, 1e-15);
    }

    #[test]
    fn tabs_crlf_and_trailing_blank_lines_are_accepted() {
        let variant = REFERENCE.replace("  ", "\t").replace('\n', "\r\n") + "\r\n  \n\t\n";
        let spec = parse_rotor_file(&variant, SOURCE).expect("variant parses");
        assert_eq!(spec, reference());
    }

    #[test]
    fn leading_byte_order_mark_is_ignored() {
        let spec = parse_rotor_file(&format!("\u{feff}{REFERENCE}"), SOURCE).expect("parses");
        assert_eq!(spec, reference());
    }

    #[test]
    fn load_rotor_file_reads_reference() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/rk4-rotor.txt");
        let spec = load_rotor_file(&path).expect("loads");
        assert_eq!(spec.source, path.display().to_string());
        assert_eq!(spec.stations, reference().stations);
    }

    #[test]
    fn load_missing_file_is_io_error() {
        let path = Path::new("/nonexistent/rotor.txt");
        let error = load_rotor_file(path).expect_err("missing file");
        assert!(matches!(&error, RotorFileError::Io { path: p, .. } if p == path));
        assert!(error.to_string().contains("/nonexistent/rotor.txt"));
        assert!(std::error::Error::source(&error).is_some());
    }

    // ---- one test per error kind --------------------------------------

    #[test]
    fn error_missing_line() {
        assert_eq!(
            parse_err(""),
            (
                1,
                1,
                ParseErrorKind::MissingLine {
                    expected: "title line 1"
                }
            )
        );
        assert_eq!(
            parse_err(&first_lines(REFERENCE, 4)),
            (
                5,
                1,
                ParseErrorKind::MissingLine {
                    expected: "line 5: four header numbers"
                }
            )
        );
    }

    #[test]
    fn error_missing_trailer_after_stations() {
        let text = first_lines(REFERENCE, 35) + "\n\n";
        assert_eq!(
            parse_err(&text),
            (
                36,
                1,
                ParseErrorKind::MissingLine {
                    expected: "the trailer line with 4 numbers"
                }
            )
        );
        let text = first_lines(REFERENCE, 36);
        assert_eq!(
            parse_err(&text),
            (
                37,
                1,
                ParseErrorKind::MissingLine {
                    expected: "the last trailer line with 1 number"
                }
            )
        );
    }

    #[test]
    fn error_missing_station() {
        let (line, column, kind) = parse_err(&first_lines(REFERENCE, 15));
        assert_eq!((line, column), (16, 1));
        assert_eq!(
            kind,
            ParseErrorKind::MissingStation {
                index: 11,
                declared: 30
            }
        );
        assert!(kind.to_string().contains("station row 11 of 30"));
    }

    #[test]
    fn error_extra_station_row() {
        let extra = "0. 0.0 0.5 0. 0. 0. 30 0.287 0 0 0 0";
        let text = TOY.replace(
            "10 0. 200000. 100.",
            &format!("  {extra}\n10 0. 200000. 100."),
        );
        assert_eq!(
            parse_err(&text),
            (8, 3, ParseErrorKind::ExtraStationRow { declared: 2 })
        );
    }

    #[test]
    fn error_not_a_number() {
        let (line, column, kind) = parse_err(&corrupt(REFERENCE, 19, 2, "0.39x"));
        assert_eq!((line, column), (19, 17));
        assert_eq!(
            kind,
            ParseErrorKind::NotANumber {
                field: OUTER_DIAMETER,
                found: "0.39x".into()
            }
        );
        let (line, column, kind) = parse_err(&corrupt(REFERENCE, 5, 3, "zero"));
        assert_eq!((line, column), (5, 9));
        assert!(matches!(
            kind,
            ParseErrorKind::NotANumber {
                field: HEADER_LINE_5,
                ..
            }
        ));
        let (line, column, kind) = parse_err(&corrupt(REFERENCE, 3, 0, "thirty"));
        assert_eq!((line, column), (3, 1));
        assert!(matches!(
            kind,
            ParseErrorKind::NotANumber {
                field: STATION_COUNT,
                ..
            }
        ));
    }

    #[test]
    fn error_not_finite() {
        for bad in ["nan", "NaN", "inf", "-infinity", "1e999"] {
            let (line, column, kind) = parse_err(&corrupt(REFERENCE, 19, 0, bad));
            assert_eq!((line, column), (19, 1));
            assert_eq!(
                kind,
                ParseErrorKind::NotFinite {
                    field: ADDED_MASS,
                    found: bad.into()
                }
            );
        }
        let (line, column, kind) = parse_err(&corrupt(REFERENCE, 36, 2, "inf"));
        assert_eq!((line, column), (36, 7));
        assert!(matches!(
            kind,
            ParseErrorKind::NotFinite { field: TRAILER, .. }
        ));
    }

    #[test]
    fn error_not_an_integer() {
        for bad in ["30.5", "-3", "30."] {
            assert_eq!(
                parse_err(&corrupt(REFERENCE, 3, 0, bad)),
                (
                    3,
                    1,
                    ParseErrorKind::NotAnInteger {
                        field: STATION_COUNT,
                        found: bad.into()
                    }
                )
            );
        }
    }

    #[test]
    fn error_zero_stations() {
        assert_eq!(
            parse_err(&corrupt(REFERENCE, 3, 0, "0")),
            (3, 1, ParseErrorKind::ZeroStations)
        );
    }

    #[test]
    fn error_too_few_columns() {
        // Station 1 of the toy file without its last flag: 11 fields, label
        // at column 36 is where the 12th field was expected.
        let text = replace_line(TOY, 6, "0. 1.0 0.5 0. 0. 0. 30 0.287 1 1 0 \"a\"");
        assert_eq!(
            parse_err(&text),
            (
                6,
                36,
                ParseErrorKind::TooFewColumns {
                    record: "station row (8 numbers and 4 flags)",
                    expected: 12,
                    found: 11
                }
            )
        );
        let text = replace_line(TOY, 7, "0. 0.0 0.5 0. 0. 0. 30   ");
        let (line, column, kind) = parse_err(&text);
        assert_eq!((line, column), (7, 23));
        assert!(matches!(
            kind,
            ParseErrorKind::TooFewColumns {
                expected: 12,
                found: 7,
                ..
            }
        ));
        let (line, column, kind) = parse_err(&replace_line(REFERENCE, 5, "-1 -3 2"));
        assert_eq!((line, column), (5, 8));
        assert!(matches!(
            kind,
            ParseErrorKind::TooFewColumns {
                expected: 4,
                found: 3,
                ..
            }
        ));
        let (line, column, kind) = parse_err(&replace_line(REFERENCE, 20, ""));
        assert_eq!((line, column), (20, 1));
        assert!(matches!(
            kind,
            ParseErrorKind::TooFewColumns {
                expected: 12,
                found: 0,
                ..
            }
        ));
    }

    #[test]
    fn error_non_positive() {
        let cases = [
            (1, "0", 9, ELEMENT_LENGTH, 0.0),
            (1, "-0.5", 9, ELEMENT_LENGTH, -0.5),
            (2, "0.", 17, OUTER_DIAMETER, 0.0),
            (6, "-30", 49, YOUNGS_MODULUS, -30.0),
            (7, "0", 53, DENSITY, 0.0),
        ];
        for (index, bad, column, field, value) in cases {
            assert_eq!(
                parse_err(&corrupt(REFERENCE, 19, index, bad)),
                (19, column, ParseErrorKind::NonPositive { field, value }),
                "field {index} = {bad}"
            );
        }
    }

    #[test]
    fn error_negative() {
        let cases = [
            (0, 1, ADDED_MASS),
            (3, 25, INNER_DIAMETER),
            (4, 33, POLAR_INERTIA),
            (5, 41, TRANSVERSE_INERTIA),
        ];
        for (index, column, field) in cases {
            assert_eq!(
                parse_err(&corrupt(REFERENCE, 19, index, "-1e-3")),
                (
                    19,
                    column,
                    ParseErrorKind::Negative {
                        field,
                        value: -1e-3
                    }
                ),
                "field {index}"
            );
        }
    }

    #[test]
    fn error_inner_not_below_outer() {
        for inner in ["0.394", "0.5"] {
            let (line, column, kind) = parse_err(&corrupt(REFERENCE, 19, 3, inner));
            assert_eq!((line, column), (19, 25));
            assert_eq!(
                kind,
                ParseErrorKind::InnerNotBelowOuter {
                    inner: inner.parse().expect("number"),
                    outer: 0.394
                }
            );
        }
    }

    #[test]
    fn error_bad_flag() {
        let cases = [
            (8, "2", 61, FORCE_INPUT_FLAG),
            (9, "yes", 63, SENSOR_OUTPUT_FLAG),
            (10, "1.0", 65, UNUSED_FLAG_11),
            (11, "-1", 67, UNUSED_FLAG_12),
        ];
        for (index, bad, column, field) in cases {
            assert_eq!(
                parse_err(&corrupt(REFERENCE, 19, index, bad)),
                (
                    19,
                    column,
                    ParseErrorKind::BadFlag {
                        field,
                        found: bad.into()
                    }
                )
            );
        }
    }

    #[test]
    fn error_last_element_length_non_zero() {
        let (line, column, kind) = parse_err(&corrupt(REFERENCE, 35, 1, "0.25"));
        assert_eq!((line, column), (35, 9));
        assert_eq!(
            kind,
            ParseErrorKind::LastElementLengthNonZero { value: 0.25 }
        );
        assert!(kind.to_string().contains("last station"));
    }

    #[test]
    fn error_unterminated_label() {
        let text = REFERENCE.replace("\"disk\"", "\"disk");
        assert_eq!(
            parse_err(&text),
            (19, 69, ParseErrorKind::UnterminatedLabel)
        );
    }

    #[test]
    fn error_trailing_garbage() {
        let text = REFERENCE.replace("\"disk\"", "\"disk\" extra stuff");
        assert_eq!(
            parse_err(&text),
            (
                19,
                76,
                ParseErrorKind::TrailingGarbage {
                    expected: "end of line after the quoted label",
                    found: "extra stuff".into()
                }
            )
        );
        let text = REFERENCE.replace("\"disk\"", "1 \"disk\"");
        let (line, column, kind) = parse_err(&text);
        assert_eq!((line, column), (19, 69));
        assert!(
            matches!(kind, ParseErrorKind::TrailingGarbage { found, .. } if found == "1 \"disk\"")
        );
        let (line, column, kind) = parse_err(&replace_line(REFERENCE, 4, "5 \"five\""));
        assert_eq!((line, column), (4, 3));
        assert!(matches!(kind, ParseErrorKind::TrailingGarbage { .. }));
        let (line, column, kind) = parse_err(&replace_line(REFERENCE, 37, "0.0 1"));
        assert_eq!((line, column), (37, 5));
        assert!(matches!(kind, ParseErrorKind::TrailingGarbage { found, .. } if found == "1"));
        let text = format!("{REFERENCE}\n  # comment\n");
        assert_eq!(
            parse_err(&text),
            (
                39,
                3,
                ParseErrorKind::TrailingGarbage {
                    expected: "end of file after the last trailer line",
                    found: "# comment".into()
                }
            )
        );
    }

    #[test]
    fn error_columns_count_characters_not_bytes() {
        let text = replace_line(TOY, 4, "\u{b5}\u{b5}");
        let (line, column, kind) = parse_err(&text);
        assert_eq!((line, column), (4, 1));
        assert!(matches!(kind, ParseErrorKind::NotANumber { .. }));
        let text = replace_line(TOY, 4, "\u{b5}\u{b5} x");
        let (line, column, kind) = parse_err(&text);
        assert_eq!((line, column), (4, 4));
        assert!(matches!(kind, ParseErrorKind::TrailingGarbage { .. }));
        let text = replace_line(
            TOY,
            7,
            "0. 0.0 0.5 0. 0. 0. 30 0.287 0 0 0 0 \"\u{b5}\u{b5}\" x",
        );
        let (line, column, _) = parse_err(&text);
        assert_eq!((line, column), (7, 43));
    }

    // ---- robustness ----------------------------------------------------

    /// Checks the invariants any outcome must satisfy.
    fn check_outcome(text: &str) {
        match parse_rotor_file(text, "<fuzz>") {
            Ok(spec) => {
                assert!(!spec.stations.is_empty());
                for station in &spec.stations {
                    assert!(station.added_mass_kg >= 0.0);
                    assert!(station.element_length_m.is_finite());
                    assert!(station.inner_diameter_m >= 0.0);
                    assert!(station.inner_diameter_m < station.outer_diameter_m);
                    assert!(station.youngs_modulus_pa > 0.0);
                    assert!(station.density_kg_per_m3 > 0.0);
                }
            }
            Err(error) => {
                let message = error.to_string();
                let RotorFileError::Parse { line, column, .. } = error else {
                    panic!("parse_rotor_file returned {error:?}");
                };
                assert!(line >= 1 && column >= 1);
                assert!(line <= text.lines().count() + 1);
                assert!(message.starts_with(&format!("<fuzz>:{line}:{column}: ")));
            }
        }
    }

    proptest! {
        #[test]
        fn arbitrary_strings_never_panic(text in any::<String>()) {
            check_outcome(&text);
        }

        #[test]
        fn byte_mutations_of_reference_never_panic(
            edits in proptest::collection::vec((0u8..3, any::<prop::sample::Index>(), any::<u8>()), 1..8)
        ) {
            let mut bytes = REFERENCE.as_bytes().to_vec();
            for (op, index, byte) in edits {
                let position = index.index(bytes.len() + 1);
                match op {
                    0 if position < bytes.len() => bytes[position] = byte,
                    1 => bytes.insert(position, byte),
                    _ if position < bytes.len() => { bytes.remove(position); }
                    _ => {}
                }
            }
            check_outcome(&String::from_utf8_lossy(&bytes));
        }

        #[test]
        fn field_mutations_of_reference_never_panic(
            index in any::<prop::sample::Index>(),
            replacement in prop::sample::select(vec![
                "", " ", "\"", "\"x\"", "nan", "-1", "0", "2", "1e999", "abc", "\n", "\t", "0 0",
                "\u{b5}", "-0.", "1e-300",
            ]),
        ) {
            let fields: Vec<(usize, usize)> = REFERENCE
                .char_indices()
                .filter(|&(i, c)| !c.is_whitespace()
                    && REFERENCE[..i].chars().next_back().is_none_or(char::is_whitespace))
                .map(|(i, _)| {
                    let end = REFERENCE[i..].find(char::is_whitespace).map_or(REFERENCE.len(), |n| i + n);
                    (i, end)
                })
                .collect();
            let (start, end) = fields[index.index(fields.len())];
            let text = format!("{}{}{}", &REFERENCE[..start], replacement, &REFERENCE[end..]);
            check_outcome(&text);
        }
    }
}
