//! Building a scene's measured BRDFs: each `measured` material's table asset decoded,
//! checked and built once, shared by every material (and hit) that uses it.
//!
//! It must not know about materials beyond which asset each names.

use std::collections::HashMap;
use std::sync::Arc;

use super::BuildError;
use crate::bsdf::measured::{MeasuredBrdf, MeasuredTable};
use crate::description::{AssetId, AssetStore, MaterialDesc};

/// The built tables of `materials`' `measured` entries, by asset.
pub(super) fn build_measured(
    materials: &[MaterialDesc],
    assets: &AssetStore,
) -> Result<HashMap<AssetId, Arc<MeasuredBrdf>>, BuildError> {
    let mut built = HashMap::new();
    for (i, m) in materials.iter().enumerate() {
        let MaterialDesc::Measured { asset } = m else {
            continue;
        };
        if built.contains_key(asset) {
            continue;
        }
        let bytes = assets
            .get(asset)
            .ok_or(BuildError::MissingMeasured(*asset, i))?;
        let table = MeasuredTable::decode(bytes).map_err(|e| BuildError::BadMeasured {
            id: *asset,
            material: i,
            reason: e.to_string(),
        })?;
        built.insert(*asset, Arc::new(MeasuredBrdf::new(&table)));
    }
    Ok(built)
}
