//! Request → engine → response, synchronously. The HTTP handlers run these on a blocking
//! thread; the CLI calls them directly, so both paths give byte-identical JSON.

use super::dto::{CycleRequest, CycleResponse, DynamicsResponse, KinematicsResponse, WarningDto};
use super::error::ApiError;
use crate::config::Limits;
use crate::engine::{run_dynamics, run_kinematics};

/// `POST /v1/kinematics`.
pub fn kinematics(request: &CycleRequest, ignored_fields: &[String], limits: &Limits) -> Result<KinematicsResponse, ApiError> {
    let input = request.to_model(limits.max_samples)?;
    let mut response = KinematicsResponse::from(run_kinematics(&input)?);
    response.summary.warnings.extend(ignored_field_warnings(ignored_fields));
    Ok(response)
}

/// `POST /v1/dynamics`: the kinematics plus driving forces, power and no-load energy.
pub fn dynamics(request: &CycleRequest, ignored_fields: &[String], limits: &Limits) -> Result<DynamicsResponse, ApiError> {
    let input = request.to_model(limits.max_samples)?;
    let mut response = DynamicsResponse::from(run_dynamics(&input, None)?);
    response.summary.kinematics.warnings.extend(ignored_field_warnings(ignored_fields));
    Ok(response)
}

/// `POST /v1/cycle` (and `crusher-cycle run`): everything about one cycle.
pub fn cycle(request: &CycleRequest, ignored_fields: &[String], limits: &Limits) -> Result<CycleResponse, ApiError> {
    dynamics(request, ignored_fields, limits).map(CycleResponse::from)
}

/// One `unknown_field` warning per request field that was not recognised (likely a typo).
pub fn ignored_field_warnings(ignored_fields: &[String]) -> impl Iterator<Item = WarningDto> + '_ {
    ignored_fields.iter().map(|path| WarningDto {
        code: "unknown_field".to_string(),
        message: format!("request field `{path}` is not recognised and was ignored"),
        leg: None,
        count: 0,
        first_time: None,
        last_time: None,
    })
}
