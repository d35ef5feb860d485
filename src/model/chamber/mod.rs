//! The crushing chamber (MODEL.md §7): bed pressure, crushing energy and (later) zones from the
//! liner geometry and the crushing load on the mantle.

pub mod pressure;
