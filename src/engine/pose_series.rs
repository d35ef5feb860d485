//! Six pose columns, one value per sample: the pose (x, y, z of O1 in the base frame, the Euler
//! angles α, β, γ with R = Rz(γ) Ry(β) Rx(α)) and, in the monitor, its velocity and
//! acceleration. One struct for the three; the quantity `Q` names its schema and gives each
//! column its unit.

use std::borrow::Cow;
use std::marker::PhantomData;

use serde::Serialize;
use utoipa::openapi::schema::{ArrayBuilder, KnownFormat, ObjectBuilder, Schema, SchemaFormat, Type};
use utoipa::openapi::RefOr;
use utoipa::{PartialSchema, ToSchema};

/// Pose columns x, y, z, α, β, γ of the quantity `Q`, one value per sample.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct PoseColumns<Q> {
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub z: Vec<f64>,
    pub alpha: Vec<f64>,
    pub beta: Vec<f64>,
    pub gamma: Vec<f64>,
    #[serde(skip)]
    quantity: PhantomData<Q>,
}

/// The pose (m, rad).
pub type PoseSeries = PoseColumns<Pose>;
/// The pose velocity (m/s, rad/s).
pub type PoseVelocitySeries = PoseColumns<PoseVelocity>;
/// The pose acceleration (m/s², rad/s²).
pub type PoseAccelerationSeries = PoseColumns<PoseAcceleration>;

/// What a [`PoseColumns`] holds: its schema's name and description, and its column of
/// [`COLUMN_DOCS`].
pub trait PoseQuantity {
    const SCHEMA: &'static str;
    const DESCRIPTION: &'static str;
    const DOCS: usize;
}

#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Pose;
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PoseVelocity;
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PoseAcceleration;

impl PoseQuantity for Pose {
    const SCHEMA: &'static str = "PoseSeries";
    const DESCRIPTION: &'static str = "Pose columns, one value per sample.";
    const DOCS: usize = 0;
}

impl PoseQuantity for PoseVelocity {
    const SCHEMA: &'static str = "PoseVelocitySeries";
    const DESCRIPTION: &'static str = "Pose velocity per sample, columnar.";
    const DOCS: usize = 1;
}

impl PoseQuantity for PoseAcceleration {
    const SCHEMA: &'static str = "PoseAccelerationSeries";
    const DESCRIPTION: &'static str = "Pose acceleration per sample, columnar.";
    const DOCS: usize = 2;
}

/// Each column's name and its description for the pose, its velocity and its acceleration.
const COLUMN_DOCS: [(&str, [&str; 3]); 6] = [
    ("x", ["Position x of O1, base frame (m).", "ẋ of O1, base frame (m/s).", "ẍ of O1, base frame (m/s²)."]),
    ("y", ["Position y of O1, base frame (m).", "ẏ of O1, base frame (m/s).", "ÿ of O1, base frame (m/s²)."]),
    ("z", ["Position z of O1, base frame (m).", "ż of O1, base frame (m/s).", "z̈ of O1, base frame (m/s²)."]),
    ("alpha", ["Euler angle α about X (rad), R = Rz(γ) Ry(β) Rx(α).", "α̇ (rad/s).", "α̈ (rad/s²)."]),
    ("beta", ["Euler angle β about Y (rad).", "β̇ (rad/s).", "β̈ (rad/s²)."]),
    ("gamma", ["Euler angle γ about Z (rad).", "γ̇ (rad/s).", "γ̈ (rad/s²)."]),
];

impl<Q> PoseColumns<Q> {
    /// From the columns x, y, z, α, β, γ.
    pub fn from_columns([x, y, z, alpha, beta, gamma]: [Vec<f64>; 6]) -> Self {
        Self { x, y, z, alpha, beta, gamma, quantity: PhantomData }
    }

    /// The columns x, y, z, α, β, γ.
    pub fn columns(&self) -> [&[f64]; 6] {
        [&self.x, &self.y, &self.z, &self.alpha, &self.beta, &self.gamma]
    }

    /// Not returned (no samples kept).
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }
}

impl<Q: PoseQuantity> PartialSchema for PoseColumns<Q> {
    fn schema() -> RefOr<Schema> {
        let double = Some(SchemaFormat::KnownFormat(KnownFormat::Double));
        let mut object = ObjectBuilder::new().schema_type(Type::Object).description(Some(Q::DESCRIPTION));
        for (name, docs) in COLUMN_DOCS {
            let column = ArrayBuilder::new()
                .items(ObjectBuilder::new().schema_type(Type::Number).format(double.clone()))
                .description(Some(docs[Q::DOCS]));
            object = object.property(name, column).required(name);
        }
        object.into()
    }
}

impl<Q: PoseQuantity> ToSchema for PoseColumns<Q> {
    fn name() -> Cow<'static, str> {
        Cow::Borrowed(Q::SCHEMA)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The columns come back in the order they went in, and each schema lists them under their
    /// names with its quantity's units (the answers' JSON is pinned by the goldens).
    #[test]
    fn columns_keep_their_order_and_each_schema_its_units() {
        let series = PoseSeries::from_columns(std::array::from_fn(|j| vec![j as f64]));
        assert_eq!(series.columns().map(|c| c[0]), [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]);
        let RefOr::T(Schema::Object(velocity)) = PoseVelocitySeries::schema() else { panic!("an object") };
        assert_eq!(velocity.required, COLUMN_DOCS.map(|(name, _)| name.to_string()));
        let RefOr::T(Schema::Array(x)) = &velocity.properties["x"] else { panic!("an array") };
        assert_eq!(x.description.as_deref(), Some("ẋ of O1, base frame (m/s)."));
    }
}
