$schema: "https://json-schema.org/draft/2020-12/schema"
description: >
  wildsmoke configuration. `scenes` says what each clip is (inputs only, DESIGN.md); the
  stage sections say what the method does. Cores and memory belong on the command line.
type: object
additionalProperties: false
required: [scenes]
properties:
  scenes:
    type: object
    description: scenes keyed by name; the name is the {scene} wildcard
    propertyNames: {pattern: "^[A-Za-z0-9_-]+$"}
    minProperties: 1
    additionalProperties: {$ref: "#/$defs/scene"}
  ingest:
    type: object
    additionalProperties: false
    default: {}
    properties:
      max_size: {type: integer, minimum: 16, maximum: 4096, default: 512, description: long side of the working size in px (never upscaled)}
      folder_fps: {type: number, exclusiveMinimum: 0, default: 24, description: frame rate of a frame folder (a video file carries its own)}
  annotate:
    type: object
    additionalProperties: false
    default: {}
    properties:
      grabcut_iterations: {type: integer, minimum: 1, maximum: 50, default: 5, description: GrabCut iterations for a box prompt}
  masks:
    type: object
    default: {}
    description: MaskConfig fields (wildsmoke/masks.py)
  dehaze:
    type: object
    default: {}
    description: DehazeConfig fields (wildsmoke/dehaze.py)
  evaluate:
    type: object
    additionalProperties: false
    default: {}
    properties:
      gt_alpha_threshold: {type: number, minimum: 0, maximum: 1, default: 0.03, description: ground-truth opacity above which a pixel counts as smoke}
$defs:
  path: {type: string, minLength: 1}
  scene:
    type: object
    additionalProperties: false
    required: [video, smoke, frames]
    oneOf:
      - required: [reference_mask]
        not: {required: [box]}
      - required: [box]
        not: {required: [reference_mask]}
    properties:
      video: {$ref: "#/$defs/path", description: "mp4/avi/mov file or a folder of png/jpg frames"}
      reference_mask: {$ref: "#/$defs/path", description: "png of frame 0, nonzero = smoke"}
      box:
        description: "[x0, y0, x1, y1] around the smoke in frame 0, source pixels (the SAM click)"
        type: array
        items: {type: number, minimum: 0}
        minItems: 4
        maxItems: 4
      smoke: {enum: [light, dense, auto], description: smoke type; auto decides from background visibility}
      frames:
        type: object
        additionalProperties: false
        required: [total, train]
        properties:
          total: {type: integer, minimum: 2, description: frames kept from the clip's start}
          train: {type: integer, minimum: 1, description: "training frames; the rest are future frames (round(0.89 * total))"}
      dust3r: {$ref: "#/$defs/path", description: dust3r.npz (DESIGN.md)}
      masks: {$ref: "#/$defs/path", description: folder of png masks to import, one a frame in name order}
      views: {$ref: "#/$defs/path", description: folder of SV4D 2.0 mp4 outputs to import}
      gt: {$ref: "#/$defs/path", description: gt.npz ground truth (synthetic scenes)}
      simulate: {type: object, description: simulation scenarios}
