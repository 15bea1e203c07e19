//! Radiance object types, in the order of Radiance's `otypes.h` (the index is
//! the type number that frozen octrees and meshes store).

/// Every primitive and modifier type of Radiance 6.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum ObjType {
    Polygon = 0, Cone, Sphere, Texfunc, Ring, Cylinder, Instance, Cup, Bubble, Tube, Mesh,
    Alias, Plastic, Metal, Glass, Trans, Dielectric, Plastic2, Metal2, Trans2, Interface,
    Plasfunc, Metfunc, Brightfunc, Brightdata, Brighttext, Colorpict, Glow, Source, Light,
    Illum, Spotlight, Mist, Mirror, Transfunc, BRTDfunc, BSDF, ABSDF, WGMDfunc, Plasdata,
    Metdata, Transdata, Colorfunc, Antimatter, Colordata, Colortext, Texdata, Mixfunc,
    Mixdata, Mixtext, Mixpict, Prism1, Prism2, Ashik2, Spectrum, Specfile, Specfunc,
    Specdata, Specpict,
}

/// Radiance's type names, indexed by `ObjType as usize`.
pub const TYPE_NAMES: [&str; 59] = [
    "polygon", "cone", "sphere", "texfunc", "ring", "cylinder", "instance", "cup", "bubble",
    "tube", "mesh", "alias", "plastic", "metal", "glass", "trans", "dielectric", "plastic2",
    "metal2", "trans2", "interface", "plasfunc", "metfunc", "brightfunc", "brightdata",
    "brighttext", "colorpict", "glow", "source", "light", "illum", "spotlight", "mist",
    "mirror", "transfunc", "BRTDfunc", "BSDF", "aBSDF", "WGMDfunc", "plasdata", "metdata",
    "transdata", "colorfunc", "antimatter", "colordata", "colortext", "texdata", "mixfunc",
    "mixdata", "mixtext", "mixpict", "prism1", "prism2", "ashik2", "spectrum", "specfile",
    "specfunc", "specdata", "specpict",
];

const ALL: [ObjType; 59] = {
    use ObjType::*;
    [
        Polygon, Cone, Sphere, Texfunc, Ring, Cylinder, Instance, Cup, Bubble, Tube, Mesh,
        Alias, Plastic, Metal, Glass, Trans, Dielectric, Plastic2, Metal2, Trans2, Interface,
        Plasfunc, Metfunc, Brightfunc, Brightdata, Brighttext, Colorpict, Glow, Source, Light,
        Illum, Spotlight, Mist, Mirror, Transfunc, BRTDfunc, BSDF, ABSDF, WGMDfunc, Plasdata,
        Metdata, Transdata, Colorfunc, Antimatter, Colordata, Colortext, Texdata, Mixfunc,
        Mixdata, Mixtext, Mixpict, Prism1, Prism2, Ashik2, Spectrum, Specfile, Specfunc,
        Specdata, Specpict,
    ]
};

/// Broad class of a type (Radiance's T_S, T_M, T_P, ... flags).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TypeClass { Surface, Volume, Material, Pattern, Texture, Mixture, Alias }

impl ObjType {
    /// Type from its Radiance name (`"polygon"`, `"plastic"`, ...).
    pub fn from_name(name: &str) -> Option<ObjType> {
        TYPE_NAMES.iter().position(|n| *n == name).map(|i| ALL[i])
    }
    /// Type from its number in `otypes.h`.
    pub fn from_index(i: usize) -> Option<ObjType> { ALL.get(i).copied() }
    /// Radiance's name for the type.
    pub fn name(self) -> &'static str { TYPE_NAMES[self as usize] }
    /// Which family the type belongs to.
    pub fn class(self) -> TypeClass {
        use ObjType::*;
        match self {
            Polygon | Cone | Sphere | Ring | Cylinder | Cup | Bubble | Tube | Source => TypeClass::Surface,
            Instance | Mesh => TypeClass::Volume,
            Alias => TypeClass::Alias,
            Texfunc | Texdata => TypeClass::Texture,
            Brightfunc | Brightdata | Brighttext | Colorpict | Colorfunc | Colordata | Colortext
            | Spectrum | Specfile | Specfunc | Specdata | Specpict => TypeClass::Pattern,
            Mixfunc | Mixdata | Mixtext | Mixpict => TypeClass::Mixture,
            _ => TypeClass::Material,
        }
    }
    /// True for geometry (surfaces, instances, meshes): things that cannot modify others.
    pub fn is_geometry(self) -> bool { matches!(self.class(), TypeClass::Surface | TypeClass::Volume) }
    /// True for light-emitting materials (light, illum, glow, spotlight).
    pub fn is_light(self) -> bool {
        matches!(self, ObjType::Light | ObjType::Illum | ObjType::Glow | ObjType::Spotlight)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn names_round_trip() {
        for (i, n) in TYPE_NAMES.iter().enumerate() {
            let t = ObjType::from_name(n).unwrap();
            assert_eq!(t as usize, i);
            assert_eq!(t.name(), *n);
        }
        assert_eq!(ObjType::from_name("aBSDF"), Some(ObjType::ABSDF));
        assert_eq!(ObjType::from_name("nosuch"), None);
    }
}
