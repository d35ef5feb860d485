//! The trajectory DTOs (harmonic, sampled, gyration) and `POST /v1/trajectory/fit`.

use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

use crate::model::csv::parse_sample_table;
use crate::model::math::{Vec3, Vec6};
use crate::model::trajectory::{Gyration, Periodicity, SampleConversion, Sampled};
use crate::model::validation::ValidationError;

/// Unit of the x, y, z sample columns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
#[schema(as = LengthUnit)]
pub enum LengthUnitDto {
    /// Metres.
    M,
    /// Millimetres (seed Table 2).
    Mm,
}

/// Unit of the α, β, γ sample columns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
#[schema(as = AngleUnit)]
pub enum AngleUnitDto {
    /// Radians (seed Table 2).
    Rad,
    /// Degrees.
    Deg,
}

/// Units of sampled poses. Defaults: `m`/`rad` for `pose`, `mm`/`rad` for `csv` (seed Table 2).
#[derive(Debug, Clone, Default, Serialize, Deserialize, ToSchema)]
#[schema(as = SampleUnits)]
pub struct SampleUnitsDto {
    /// Unit of x, y, z (DX, DY, DZ): `m` or `mm`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub length: Option<LengthUnitDto>,
    /// Unit of α, β, γ (AX, AY, AZ): `rad` or `deg`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub angle: Option<AngleUnitDto>,
}

/// A sampled trajectory (MODEL.md §2), interpolated by a C² cubic spline: periodic when
/// `periodic` is true (the samples cover whole periods, the last sample closes the last period
/// and repeats the first pose), natural (zero second derivative at both ends) otherwise.
/// Give either `t` + `pose` or `csv`. At least 4 samples, times strictly increasing, at most the
/// per-request sample limit; analysis times must lie inside [t₀, tₙ]: the spline does not
/// extrapolate. Angles are Euler ZYX angles like every pose.
#[derive(Debug, Clone, Default, Serialize, Deserialize, ToSchema)]
#[schema(as = Samples)]
pub struct SamplesDto {
    /// Sample times (s), strictly increasing; with `pose`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub t: Option<Vec<f64>>,
    /// One pose [x, y, z, α, β, γ] per time, in `units` (default m, rad); absolute unless `relative_to_home`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pose: Option<Vec<[f64; 6]>>,
    /// The samples as CSV text in the seed's Table 2 layout: a header row `Time,AX,AY,AZ,DX,DY,DZ`
    /// (any order) and one row per sample, Time in s, AX/AY/AZ (→ α, β, γ) in rad, DX/DY/DZ
    /// (→ x, y, z) in mm unless `units` says otherwise. Relative to `design.home` unless `relative_to_home` is false.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub csv: Option<String>,
    /// Units of the pose columns (defaults: m and rad for `pose`, mm and rad for `csv`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub units: Option<SampleUnitsDto>,
    /// Positions are displacements of O1 about `design.home` (true) or absolute base-frame positions (false).
    /// Default: true for `csv` (seed Table 2 gives O1 relative to its initial point, DZ = 0 throughout), false for `pose`.
    /// Angles are always absolute (the home orientation is R = I).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub relative_to_home: Option<bool>,
    /// The samples cover whole periods (periodic spline); default false (natural spline).
    #[serde(default)]
    pub periodic: bool,
    /// Number of whole periods covered when `periodic` (dimensionless count, default 1): ω = 2π·periods/(tₙ − t₀).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub periods: Option<u32>,
}

/// Raw samples converted to absolute SI rows, and whether a home offset is still missing.
pub struct SampleRows {
    pub t: Vec<f64>,
    pub pose: Vec<Vec6>,
    /// Samples were relative to home but no home was known: positions are displacements.
    pub relative: bool,
}

impl SamplesDto {
    /// Parse and convert the rows to SI (field paths relative to `samples`). `home` is the
    /// reference of relative samples; `None` leaves them as displacements (the fit endpoint).
    pub fn rows(&self, home: Option<Vec3>, max_samples: usize) -> Result<SampleRows, ValidationError> {
        let (t, raw, is_csv) = match (&self.t, &self.pose, &self.csv) {
            (Some(t), Some(pose), None) => {
                if t.len() > max_samples {
                    return Err(ValidationError::new(
                        "t",
                        format!("at most {max_samples} samples are allowed per request, got {}", t.len()),
                    ));
                }
                (t.clone(), pose.iter().map(|r| Vec6::from_column_slice(r)).collect(), false)
            }
            (None, None, Some(csv)) => {
                let table = parse_sample_table(csv, max_samples).map_err(|e| e.at("csv"))?;
                (table.t, table.pose, true)
            }
            (None, None, None) => {
                return Err(ValidationError::new("", "give the samples as `t` and `pose`, or as `csv`"))
            }
            (_, _, Some(_)) => {
                return Err(ValidationError::new("csv", "give either `csv` or `t` and `pose`, not both"))
            }
            (Some(_), None, None) => return Err(ValidationError::new("pose", "`t` needs `pose`: one pose per time")),
            (None, Some(_), None) => return Err(ValidationError::new("t", "`pose` needs `t`: one time per pose")),
        };
        let units = self.units.clone().unwrap_or_default();
        let length = units.length.unwrap_or(if is_csv { LengthUnitDto::Mm } else { LengthUnitDto::M });
        let angle = units.angle.unwrap_or(AngleUnitDto::Rad);
        let relative = self.relative_to_home.unwrap_or(is_csv);
        let conversion = SampleConversion {
            length_scale: match length {
                LengthUnitDto::M => 1.0,
                LengthUnitDto::Mm => 1e-3,
            },
            angle_scale: match angle {
                AngleUnitDto::Rad => 1.0,
                AngleUnitDto::Deg => std::f64::consts::PI / 180.0,
            },
            origin: if relative { home.unwrap_or_else(Vec3::zeros) } else { Vec3::zeros() },
        };
        let pose = raw.iter().map(|r| conversion.apply(r)).collect();
        Ok(SampleRows { t, pose, relative: relative && home.is_none() })
    }

    fn periodicity(&self) -> Result<Periodicity, ValidationError> {
        match (self.periodic, self.periods) {
            (true, p) => Ok(Periodicity::Periods(p.unwrap_or(1))),
            (false, None) => Ok(Periodicity::None),
            (false, Some(_)) => Err(ValidationError::new("periods", "only meaningful with `periodic: true`")),
        }
    }

    /// The spline trajectory; field paths relative to `samples`.
    pub fn to_model(&self, home: Vec3, max_samples: usize) -> Result<Sampled, ValidationError> {
        let rows = self.rows(Some(home), max_samples)?;
        self.sampled(rows.t, rows.pose, max_samples)
    }

    /// The spline through converted rows: validates times (strictly increasing, ≥ 4) and values.
    pub fn sampled(&self, t: Vec<f64>, pose: Vec<Vec6>, max_samples: usize) -> Result<Sampled, ValidationError> {
        let periodicity = self.periodicity()?;
        // Errors in rows of a CSV are better named by line than by `pose[k]`; `t`/`pose` paths are kept.
        Sampled::new(t, pose, periodicity, max_samples)
            .map_err(|e| if self.csv.is_some() { csv_row_error(e) } else { e })
    }
}

/// `pose[k][j]` / `t[k]` of a CSV become `csv` with the data row number (header is row 0).
fn csv_row_error(e: ValidationError) -> ValidationError {
    match e.field.first_index() {
        Some(k) => ValidationError::new("csv", format!("data row {}: {}", k + 1, e.reason)),
        None => ValidationError::new("csv", e.reason),
    }
}

/// Gyration of the mantle (MODEL.md §2): the mantle axis tilted by the eccentric angle θ about
/// `pivot`, precessing at ω: `R(t) = Rz(φ) Ry(θ) Rz(−φ) Rz(spin·t)`, `φ = ωt + phase`,
/// `p(t) = pivot + R(t)(home − pivot)`. Poses are reported as Euler ZYX angles; derivatives are analytic.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[schema(as = Gyration)]
pub struct GyrationDto {
    /// Precession (gyration) rate ω (rad/s); the sign is the sense about +Z.
    pub omega: f64,
    /// Eccentric angle θ between the mantle axis and the vertical (rad), 0 … 85°.
    pub eccentric_angle: f64,
    /// Pivot point, base frame (m): the fixed point of the gyration (e.g. the spherical bearing).
    pub pivot: [f64; 3],
    /// Offset of the precession angle, φ = ωt + phase (rad); default 0: at t = 0 the axis leans towards +X.
    #[serde(default)]
    pub phase: f64,
    /// Rotation rate of the mantle about its own axis (rad/s), the twist of the swing–twist decomposition; default 0 (no spin).
    #[serde(default)]
    pub spin: f64,
}

impl GyrationDto {
    pub fn to_model(&self, home: Vec3) -> Result<Gyration, ValidationError> {
        Gyration {
            omega: self.omega,
            eccentric_angle: self.eccentric_angle,
            pivot: Vec3::from_column_slice(&self.pivot),
            home,
            phase: self.phase,
            spin: self.spin,
        }
        .validated()
    }
}

// ---------------------------------------------------------------- POST /v1/trajectory/fit

/// Fit a harmonic (seed eq. 51 form) to samples: `POST /v1/trajectory/fit`. As `text/csv`, the
/// body is the CSV and the options are query parameters.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct FitRequest {
    pub samples: SamplesDto,
    /// Fundamental angular frequency ω (rad/s); estimated from the samples when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub omega: Option<f64>,
    /// Search interval [min, max] for the estimate of ω (rad/s); default [2π/span, Nyquist/order].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub omega_range: Option<[f64; 2]>,
    /// Harmonic order K (dimensionless count, 0 … 64); default 1 (seed eq. 51).
    #[serde(default = "default_order")]
    pub order: usize,
    /// Home position (m) for samples relative to home; without it the fitted mean positions are displacements about home.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub home: Option<[f64; 3]>,
}

fn default_order() -> usize {
    1
}

/// Query parameters of `POST /v1/trajectory/fit` with a `text/csv` body.
#[derive(Debug, Clone, Default, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct FitQuery {
    /// Fundamental angular frequency ω (rad/s); estimated when absent.
    pub omega: Option<f64>,
    /// Lower end of the ω search (rad/s).
    pub omega_min: Option<f64>,
    /// Upper end of the ω search (rad/s).
    pub omega_max: Option<f64>,
    /// Harmonic order K (default 1).
    pub order: Option<usize>,
    /// Unit of DX, DY, DZ: `mm` (default) or `m`.
    pub length_unit: Option<LengthUnitDto>,
    /// Unit of AX, AY, AZ: `rad` (default) or `deg`.
    pub angle_unit: Option<AngleUnitDto>,
    /// DX, DY, DZ are displacements about home (default true).
    pub relative_to_home: Option<bool>,
    /// Home position `x,y,z` (m), comma-separated.
    pub home: Option<String>,
}

impl FitQuery {
    /// The JSON request equivalent to this query and CSV body.
    pub fn into_request(self, csv: String) -> Result<FitRequest, ValidationError> {
        let omega_range = match (self.omega_min, self.omega_max) {
            (Some(a), Some(b)) => Some([a, b]),
            (None, None) => None,
            _ => return Err(ValidationError::new("omega_min", "give both `omega_min` and `omega_max`, or neither")),
        };
        let home = match &self.home {
            None => None,
            Some(s) => {
                let v: Vec<f64> =
                    s.split(',').map(|x| x.trim().parse::<f64>()).collect::<Result<_, _>>().map_err(|_| {
                        ValidationError::new("home", format!("must be three numbers `x,y,z` in m, got `{s}`"))
                    })?;
                Some(<[f64; 3]>::try_from(v).map_err(|_| {
                    ValidationError::new("home", format!("must be three numbers `x,y,z` in m, got `{s}`"))
                })?)
            }
        };
        let units = (self.length_unit.is_some() || self.angle_unit.is_some())
            .then_some(SampleUnitsDto { length: self.length_unit, angle: self.angle_unit });
        Ok(FitRequest {
            samples: SamplesDto {
                csv: Some(csv),
                units,
                relative_to_home: self.relative_to_home,
                ..Default::default()
            },
            omega: self.omega,
            omega_range,
            order: self.order.unwrap_or(1),
            home,
        })
    }
}

// ---------------------------------------------------------------- POST /v1/forward-kinematics
