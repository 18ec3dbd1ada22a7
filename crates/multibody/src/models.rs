//! The model files in `models/`, built into the library.

/// `models/double_wishbone.urdf`: `tests/data/vehicles/double_wishbone.json` encoded.
pub const DOUBLE_WISHBONE: &str = include_str!("../../../models/double_wishbone.urdf");
/// `models/macpherson.urdf`: `tests/data/vehicles/macpherson.json` encoded.
pub const MACPHERSON: &str = include_str!("../../../models/macpherson.urdf");
/// `models/quarter_car.urdf`: the thesis's simple linear model (Fig. 5.2, Table 4.1).
pub const QUARTER_CAR: &str = include_str!("../../../models/quarter_car.urdf");

/// A built-in model file by its command-line name.
pub fn builtin(name: &str) -> Option<(&'static str, &'static str)> {
    match name {
        "double-wishbone" => Some((DOUBLE_WISHBONE, "models/double_wishbone.urdf")),
        "macpherson" => Some((MACPHERSON, "models/macpherson.urdf")),
        "quarter-car-urdf" => Some((QUARTER_CAR, "models/quarter_car.urdf")),
        _ => None,
    }
}
