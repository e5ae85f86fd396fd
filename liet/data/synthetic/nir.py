"""Near-infrared reflectance of the synthetic materials at the LiDAR wavelength (905 nm).

Every material of a scene gets a Lambertian-equivalent reflectance ``rho`` at 905 nm, the
quantity a calibrated LiDAR reports as "reflectivity" (docs/data.md, "LiDAR sensor modes").
The values come from published spectral measurements, per class of material, in
:data:`NIR_CLASSES`. A class either draws ``rho`` uniformly in its range, or, where the
visible albedo and the 905 nm reflectance of a material are physically linked, derives it
from the material's visible albedo:

- ``ratio`` classes (asphalt, concrete, roofing, neutral paints): one substance sets both
  the visible and the NIR reflectance, and its spectrum is smooth between 0.55 and 0.9 um,
  so ``rho = gray * r`` with ``gray`` the mean linear visible albedo and ``r`` drawn in the
  class's ratio range (the measured ratio of the 0.905 um to the visible reflectance);
- painted surfaces by colour (:func:`paint_class`): a paint's pigments decide both its
  colour and its NIR reflectance, but not through its gray level. Titanium dioxide
  (white) and carbon black (grey, black) are spectrally flat from the visible to 1 um,
  so white, grey and black paints keep ``rho`` close to their visible gray level; the
  pigments that colour a paint (iron oxides, chromium oxide, phthalocyanines, organic
  reds and yellows) absorb in the visible only and are weak absorbers at 905 nm, so a
  coloured paint is much brighter at 905 nm than its visible gray level, however dark
  it looks.

The value of ``rho`` is always clipped to ``[low, high]`` of its class; a range spans the
measured samples of its class (new to aged, clean to soiled, dry). The numbers are
approximate readings (about +-0.03) of the cited measurements at 0.905 um, where every
spectrum here is smooth; the visible values quoted for USGS samples are the means of
their ASCII records around 450, 550 and 650 nm. The 905 nm readings come from the
published spectra and papers, not from a re-computation on the library files (the
splib07a record of a sample, at the channel of 0.905 um of
``splib07a_Wavelengths_ASD_0.35-2.5_microns_2151_ch.txt``, is the check to run where a
number matters). They are the physics of the data set: nothing here is tuned to a model.

Sources (cited by short key in the table):

- [USGS07] Kokaly, R.F., Clark, R.N., Swayze, G.A., et al., 2017, USGS Spectral Library
  Version 7, U.S. Geological Survey Data Series 1035 (splib07a, ASD spectra, chapter A
  "Artificial materials" and chapter V "Vegetation").
- [ECO19] Meerdink, S.K., Hook, S.J., Roberts, D.A., Abbott, E.A., 2019, The ECOSTRESS
  spectral library version 1.0, Remote Sensing of Environment 230, 111196 (formerly the
  ASTER library: Baldridge, A.M., et al., 2009, The ASTER spectral library version 2.0,
  Remote Sensing of Environment 113, 711-715).
- [HER04] Herold, M., Roberts, D.A., Gardner, M.E., Dennison, P.E., 2004, Spectrometry for
  urban area remote sensing -- development and analysis of a spectral library from 350
  to 2400 nm, Remote Sensing of Environment 91, 304-319.
- [HER08] Herold, M., Roberts, D.A., Noronha, V., Smadi, O., 2008, Imaging spectrometry and
  asphalt road surface condition mapping, Transportation Research Part C 16, 153-166
  (asphalt brightens with age as the binder wears off the mineral aggregate).
- [LEV05] Levinson, R., Berdahl, P., Akbari, H., 2005, Solar spectral optical properties of
  pigments -- Part II: survey of common colorants, Solar Energy Materials and Solar Cells
  89, 351-389 (reflectance of pigmented films over white and black substrates).
- [RUB85] Rubin, M., 1985, Optical properties of soda lime silica glasses, Solar Energy
  Materials 12, 275-288 (n = 1.51 at 0.9 um: Fresnel reflectance ((n-1)/(n+1))^2 = 0.04
  per surface at normal incidence).
- [ASN98] Asner, G.P., 1998, Biophysical and biochemical sources of variability in canopy
  reflectance, Remote Sensing of Environment 64, 234-253 (leaf, stem and bark spectra).
- [PAR23] Park, B.-K.D., Sayer, J.R., Clover, A.D., Reed, M.P., 2023, Longitudinal
  degradation of pavement marking detectability for mobile LiDAR sensing technology in
  real-world use, Sensors 23(13), 5815 (lane markings several times the reflectivity of
  the asphalt, falling with wear); Velodyne, VLP-16 user manual, "calibrated reflectivity"
  (diffuse targets report 0-100 % of a white Lambertian target, retro-reflectors above
  it, which a [0, 1] scale clips).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "NIR_CLASSES",
    "WAVELENGTH_NM",
    "NirClass",
    "nir_class_of",
    "nir_reflectance",
    "paint_class",
]

#: The LiDAR wavelength the table is for.
WAVELENGTH_NM = 905


@dataclass(frozen=True)
class NirClass:
    """The 905 nm reflectance of one class of materials.

    Attributes:
        name: class name (a key of :data:`NIR_CLASSES`).
        low, high: the range of ``rho`` (Lambertian-equivalent reflectance in [0, 1]).
        ratio: None: ``rho`` is drawn uniformly in ``[low, high]``; ``(r0, r1)``:
            ``rho = gray * r`` with ``r`` drawn in ``[r0, r1]`` (then clipped to the range).
        source: where the numbers come from and how they were read off.
    """

    name: str
    low: float
    high: float
    ratio: tuple[float, float] | None
    source: str

    def draw(self, gray: float, t: float) -> float:
        """``rho`` for a material of visible gray level ``gray`` and a uniform draw ``t``."""
        if self.ratio is None:
            value = self.low + (self.high - self.low) * t
        else:
            value = gray * (self.ratio[0] + (self.ratio[1] - self.ratio[0]) * t)
        return float(min(max(value, self.low), self.high))


_CLASSES = (
    NirClass("none", 0.0, 0.0, None, "the sky: no return"),
    NirClass(
        "asphalt",
        low=0.05,
        high=0.20,
        ratio=(1.3, 1.7),
        source="[USGS07] Asphalt GDS376 black road (old), ASD: 0.07, 0.09, 0.10 at 450, 550, "
        "650 nm and still rising at 0.905 um (about 0.13-0.15, 1.5 x the visible mean); "
        "[HER04]/[HER08] road asphalt about 0.05 (new) to 0.20 (old) at 0.9 um, always "
        "brighter in the NIR than in the visible",
    ),
    NirClass(
        "concrete",
        low=0.15,
        high=0.55,
        ratio=(1.05, 1.30),
        source="[USGS07] Concrete GDS375 light grey road: about 0.30 in the visible, 0.35 at "
        "0.905 um; [HER04] concrete roads and sidewalks 0.25-0.45 at 0.9 um, slowly "
        "rising with wavelength; [ECO19] construction concrete samples alike",
    ),
    NirClass(
        "brick",
        low=0.25,
        high=0.45,
        ratio=None,
        source="[USGS07] Brick GDS349 paving red and GDS350 dark red building brick: iron-oxide "
        "absorption below 0.6 um (visible gray 0.1-0.2), 0.3-0.4 at 0.905 um; [ECO19] red "
        "brick 0097UUUBRK alike; [HER04] red tile and brick 0.3-0.45",
    ),
    NirClass(
        "roofing",
        low=0.08,
        high=0.28,
        ratio=(1.0, 1.3),
        source="[USGS07] Asphalt_Shingle GDS367 dark grey (0.09-0.10 from 450 to 650 nm) and GDS368 "
        "light grey (0.19-0.21): mineral granules, nearly flat into the NIR, 0.1-0.25 at "
        "0.905 um; [HER04] composite shingle roofs alike",
    ),
    NirClass(
        "paint_white",
        low=0.40,
        high=0.88,
        ratio=(1.0, 1.15),
        source="[LEV05] rutile TiO2 white films: flat from 0.45 to 1 um, about 0.85 at 0.9 um when "
        "fresh, soiling lowers visible and NIR alike; rho = visible gray x 1.00-1.15",
    ),
    NirClass(
        "paint_light",
        low=0.50,
        high=0.80,
        ratio=None,
        source="[LEV05] tints of visible colourants on a TiO2 base: the colourant absorbs in the "
        "visible only, the base scatters at 905 nm: 0.5-0.8 at 0.9 um",
    ),
    NirClass(
        "paint_coloured",
        low=0.30,
        high=0.65,
        ratio=None,
        source="[LEV05] films of iron oxide red/yellow/brown, chromium oxide green, phthalocyanine "
        "blue/green and organic reds and yellows over a white substrate: 0.3-0.65 at 0.9 um "
        "while their visible gray level is 0.05-0.25",
    ),
    NirClass(
        "paint_dark",
        low=0.01,
        high=0.50,
        ratio=(1.0, 1.15),
        source="[LEV05] carbon black (with TiO2 in greys) absorbs nearly flatly from the visible "
        "to 1 um (slightly less at 0.9 um): rho = visible gray x 1.00-1.15; [USGS07] "
        "Plastic_PETE GDS382 black: about 0.05",
    ),
    NirClass(
        "glass",
        low=0.03,
        high=0.08,
        ratio=None,
        source="[RUB85] soda-lime glass, n = 1.51: Fresnel reflectance 0.04 per surface at normal "
        "incidence, plus dirt and what lies behind the pane: 0.03-0.08",
    ),
    NirClass(
        "foliage",
        low=0.40,
        high=0.60,
        ratio=None,
        source="[USGS07] Oak leaf fresh, Aspen and other green leaves: NIR plateau 0.45-0.55 at "
        "0.905 um; [ECO19] tree leaves 0.40-0.60 (canopies, hedges and bushes)",
    ),
    NirClass(
        "grass",
        low=0.35,
        high=0.55,
        ratio=None,
        source="[USGS07] Lawn grass GDS91: about 0.5 at 0.905 um; [ECO19] green grasses 0.35-0.55",
    ),
    NirClass(
        "bark",
        low=0.25,
        high=0.45,
        ratio=None,
        source="[ASN98] stem and bark spectra: 0.25-0.45 at 0.9 um; [ECO19] non-photosynthetic "
        "vegetation (bark, wood) alike; [USGS07] Cedar_Shake GDS357/GDS361 (wood) 0.3-0.5",
    ),
    NirClass(
        "metal",
        low=0.25,
        high=0.50,
        ratio=None,
        source="[USGS07] GalvanizedSheetMetal GDS334 and Sheet_Metal GDS352 corrugated galvanized: "
        "diffuse reflectance 0.3-0.5 at 0.905 um; weathered or grey-painted poles lower",
    ),
    NirClass(
        "road_paint_white",
        low=0.60,
        high=0.95,
        ratio=None,
        source="[LEV05] TiO2 white about 0.85 at 0.9 um; glass-bead retro-reflection raises the "
        "coaxial return of lane paint above a Lambertian white, wear lowers it [PAR23]: "
        "0.6-0.95 on the [0, 1] diffuse scale (clipped at 1)",
    ),
    NirClass(
        "road_paint_yellow",
        low=0.55,
        high=0.90,
        ratio=None,
        source="[LEV05] yellow colourants (organic and chromate yellows, iron oxide yellow) are "
        "NIR-reflective, so yellow lane paint is as bright at 905 nm as white; glass beads "
        "and wear as for white paint [PAR23]: 0.55-0.9",
    ),
    NirClass(
        "retroreflective_sheeting",
        low=0.85,
        high=1.0,
        ratio=None,
        source="traffic-sign sheeting is a retro-reflector: it reports at or above a white "
        "Lambertian target's reflectivity [PAR23, VLP-16 manual], clipped to 1",
    ),
)

#: The NIR classes by name.
NIR_CLASSES: dict[str, NirClass] = {c.name: c for c in _CLASSES}

# material kind (liet.data.synthetic.scene.KINDS) -> NIR class; walls and car paint are
# decided by :func:`paint_class`
_KIND_CLASS = {
    "sky": "none",
    "asphalt": "asphalt",
    "paint_white": "road_paint_white",
    "paint_yellow": "road_paint_yellow",
    "sidewalk": "concrete",
    "curb": "concrete",
    "plaza": "concrete",
    "grass": "grass",
    "brick": "brick",
    "roof": "roofing",
    "glass": "glass",
    "pole": "metal",
    "trunk": "bark",
    "foliage": "foliage",
    "sign": "retroreflective_sheeting",
}
_PAINTED = ("wall", "car")


def paint_class(albedo: tuple[float, float, float]) -> str:
    """The NIR class of a paint of linear visible colour ``albedo`` (RGB in [0, 1]).

    ``chroma = (max - min) / max`` of the RGB triple tells a neutral paint (chroma < 0.2:
    TiO2 white and carbon-black greys) from a coloured one:

    - neutral, gray >= 0.45: ``"paint_white"``; neutral, darker: ``"paint_dark"``;
    - coloured, gray >= 0.25 (tints on a white base): ``"paint_light"``;
    - coloured, darker (mass tones): ``"paint_coloured"``.
    """
    rgb = np.asarray(albedo, np.float64)
    gray = float(rgb.mean())
    top = float(rgb.max())
    chroma = (top - float(rgb.min())) / top if top > 0 else 0.0
    if chroma < 0.2:
        return "paint_white" if gray >= 0.45 else "paint_dark"
    return "paint_light" if gray >= 0.25 else "paint_coloured"


def nir_class_of(kind: str, albedo: tuple[float, float, float]) -> str:
    """The NIR class (a key of :data:`NIR_CLASSES`) of a material of ``kind``.

    Raises:
        KeyError: an unknown kind (the message lists the known ones).
    """
    if kind in _PAINTED:
        return paint_class(albedo)
    try:
        return _KIND_CLASS[kind]
    except KeyError:
        known = ", ".join(sorted([*_KIND_CLASS, *_PAINTED]))
        raise KeyError(f"no NIR class for material kind {kind!r}; known: {known}") from None


def nir_reflectance(kind: str, albedo: tuple[float, float, float], t: float) -> float:
    """The 905 nm reflectance ``rho`` in [0, 1] of a material.

    Args:
        kind: material kind (see :data:`liet.data.synthetic.scene.KINDS`).
        albedo: its linear visible RGB albedo in [0, 1].
        t: a uniform draw in [0, 1) that places it within its class.
    """
    cls = NIR_CLASSES[nir_class_of(kind, albedo)]
    gray = float(np.mean(albedo))
    value = cls.draw(gray, t)
    if cls.name == "paint_light":  # a tint is never darker at 905 nm than in the visible
        value = max(value, min(gray, cls.high))
    return value
