//! The shaped-series routes (`/v1/kinematics`, `/v1/dynamics`, `/v1/cycle`) as types: each
//! names its analysis, and its request schema is [`CycleRequest`]'s with an `output` whose
//! `fields` is the enum of that analysis' fields ([`OutputField`], from
//! `engine::Analysis::fields`, the one list of names). One Rust type, `CycleRequest`, parses all
//! three bodies (an unknown name is refused by `output::output_spec`, naming
//! `output.fields[i]`); these types only derive the schemas.

use std::borrow::Cow;
use std::marker::PhantomData;

use utoipa::openapi::schema::{ObjectBuilder, Schema, Type};
use utoipa::openapi::RefOr;
use utoipa::{PartialSchema, ToSchema};

use super::analysis;
use super::output::Format;
use super::table::Table;
use super::{CycleRequest, OutputDto, RequestError};
use crate::config::Limits;
use crate::engine::{Analysis, CycleReport, DynamicsSeries, IgnoredFields, KinematicsSeries};

/// A route answering one analysis' series, shaped by the request's `output`.
pub trait SeriesRoute: Send + Sync + 'static {
    /// The analysis the route runs.
    const ANALYSIS: Analysis;
    /// Its request schema's name (`KinematicsRequest`).
    const REQUEST: &'static str;
    /// Its `output` schema's name (`KinematicsOutput`).
    const OUTPUT: &'static str;
    /// Its answer.
    type Report: serde::Serialize + Table + ToSchema + Send + 'static;
    /// The analysis, its answer's size checked for `format` (`wire::analysis`).
    fn analyse(
        request: &CycleRequest,
        ignored_fields: &IgnoredFields,
        limits: &Limits,
        format: Format,
    ) -> Result<Self::Report, RequestError>;
}

/// `POST /v1/kinematics`.
pub struct KinematicsRoute;
/// `POST /v1/dynamics`.
pub struct DynamicsRoute;
/// `POST /v1/cycle` (also the body of `/v1/workspace`, the examples and a sweep's or an
/// optimisation's `base`).
pub struct CycleRoute;

/// The route `$route` answers `Analysis::$analysis` with `$report` from `$analyse`; its schemas
/// are `<$analysis>Request` and `<$analysis>Output`. One row a route.
macro_rules! series_route {
    ($route:ident: $analysis:ident => $report:ty, $analyse:path) => {
        impl SeriesRoute for $route {
            const ANALYSIS: Analysis = Analysis::$analysis;
            const REQUEST: &'static str = concat!(stringify!($analysis), "Request");
            const OUTPUT: &'static str = concat!(stringify!($analysis), "Output");
            type Report = $report;
            fn analyse(r: &CycleRequest, i: &IgnoredFields, l: &Limits, f: Format) -> Result<$report, RequestError> {
                $analyse(r, i, l, f)
            }
        }
    };
}

series_route!(KinematicsRoute: Kinematics => KinematicsSeries, analysis::kinematics_as);
series_route!(DynamicsRoute: Dynamics => DynamicsSeries, analysis::dynamics_as);
series_route!(CycleRoute: Cycle => CycleReport, analysis::cycle_as);

/// The request schemas of the three routes (for `#[utoipa::path]` and `#[schema(value_type)]`).
pub type KinematicsRequestSchema = RouteRequest<KinematicsRoute>;
pub type DynamicsRequestSchema = RouteRequest<DynamicsRoute>;
pub type CycleRequestSchema = RouteRequest<CycleRoute>;

/// The schema of route `R`'s request: [`CycleRequest`] with `output` a [`RouteOutput<R>`].
pub struct RouteRequest<R>(PhantomData<R>);

/// The schema of route `R`'s `output`: [`OutputDto`] with `fields` items an [`OutputField<R>`].
pub struct RouteOutput<R>(PhantomData<R>);

/// One of route `R`'s field names: a string enum of `R::ANALYSIS.fields()`.
pub struct OutputField<R>(PhantomData<R>);

impl<R: SeriesRoute> PartialSchema for OutputField<R> {
    fn schema() -> RefOr<Schema> {
        let names = R::ANALYSIS.fields().iter().map(|f| f.name());
        ObjectBuilder::new().schema_type(Type::String).enum_values(Some(names)).into()
    }
}

impl<R: SeriesRoute> ToSchema for OutputField<R> {}

impl<R: SeriesRoute> PartialSchema for RouteOutput<R> {
    fn schema() -> RefOr<Schema> {
        OutputDto::<OutputField<R>>::schema()
    }
}

impl<R: SeriesRoute> ToSchema for RouteOutput<R> {
    fn name() -> Cow<'static, str> {
        Cow::Borrowed(R::OUTPUT)
    }
}

impl<R: SeriesRoute> PartialSchema for RouteRequest<R> {
    fn schema() -> RefOr<Schema> {
        CycleRequest::<RouteOutput<R>>::schema()
    }
}

impl<R: SeriesRoute> ToSchema for RouteRequest<R> {
    fn name() -> Cow<'static, str> {
        Cow::Borrowed(R::REQUEST)
    }

    fn schemas(schemas: &mut Vec<(String, RefOr<Schema>)>) {
        // `output` is a type parameter of `CycleRequest`: its schema is named here.
        schemas.push((R::OUTPUT.to_string(), RouteOutput::<R>::schema()));
        CycleRequest::<RouteOutput<R>>::schemas(schemas);
    }
}
