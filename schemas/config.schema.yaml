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
  suite:
    type: object
    default: {}
    description: "the scene suite (bench/suite.yaml): synthetic scenes by name, made by rule synthesize and added to `scenes`"
    propertyNames: {pattern: "^[A-Za-z0-9_-]+$"}
    additionalProperties: {$ref: "#/$defs/synthetic"}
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
    additionalProperties: false
    default: {}
    description: MaskConfig fields; defaults, units and ranges are documented there (wildsmoke/masks.py)
    properties:
      smoothing_sigma: {maximum: 50.0, minimum: 0.0, type: number}
      max_side_px: {maximum: 4096, minimum: 64, type: integer}
      max_step_px: {maximum: 32.0, minimum: 1.0, type: number}
      label_band_px: {maximum: 16.0, minimum: 0.0, type: number}
      evidence_deadzone: {maximum: 6.0, minimum: 0.0, type: number}
      evidence_clip: {maximum: 20.0, minimum: 1.0, type: number}
      evidence_sigma_px: {maximum: 8.0, minimum: 0.0, type: number}
      state_clip: {maximum: 20.0, minimum: 0.5, type: number}
      state_decay: {maximum: 1.0, minimum: 0.0, type: number}
      state_rest: {maximum: 0.0, minimum: -10.0, type: number}
      label_confidence: {maximum: 1.0, minimum: 0.0, type: number}
      anchor_fraction: {maximum: 0.95, minimum: 0.0, type: number}
      memory_fraction: {maximum: 4.0, minimum: 0.0, type: number}
      samples_per_frame: {maximum: 100000, minimum: 500, type: integer}
      memory_samples_per_frame: {maximum: 100000, minimum: 0, type: integer}
      hidden_units: {maximum: 256, minimum: 4, type: integer}
      initial_steps: {maximum: 5000, minimum: 10, type: integer}
      update_steps: {maximum: 1000, minimum: 0, type: integer}
      refine_passes: {maximum: 5, minimum: 0, type: integer}
      refine_samples_per_frame: {maximum: 100000, minimum: 100, type: integer}
      refine_anchor_fraction: {maximum: 0.95, minimum: 0.0, type: number}
      refine_steps: {maximum: 10000, minimum: 10, type: integer}
      batch_size: {maximum: 65536, minimum: 64, type: integer}
      learning_rate: {maximum: 1.0, minimum: 1.0e-05, type: number}
      weight_decay: {maximum: 1.0, minimum: 0.0, type: number}
      flow_background_sigma_px: {maximum: 100.0, minimum: 1.0, type: number}
      flow_exclusion_px: {maximum: 50, minimum: 0, type: integer}
      seed: {maximum: 2147483647, minimum: 0, type: integer}
      visibility_threshold: {maximum: 1.0, minimum: 0.0, type: number}
      visibility_core_fraction: {maximum: 0.95, minimum: 0.0, type: number}
      visibility_ring_px: {maximum: 64, minimum: 2, type: integer}
      complete_reach_px: {maximum: 32, minimum: 0, type: integer}
      complete_opacity: {maximum: 1.0, minimum: 0.0, type: number}
      complete_sigma_px: {maximum: 8.0, minimum: 0.0, type: number}
      complete_window: {maximum: 10000, minimum: 1, type: integer}
      change_gain: {maximum: 20.0, minimum: 0.0, type: number}
      change_ratio: {maximum: 100.0, minimum: 1.0, type: number}
      change_sigma_px: {maximum: 8.0, minimum: 0.0, type: number}
  geometry:
    type: object
    additionalProperties: false
    default: {}
    description: GeometryConfig fields (wildsmoke/cameras/pointmaps.py), the geometry stage of DUSt3R scenes
    properties:
      conf_threshold: {type: number, minimum: 1.0, default: 2.0, description: "a DUSt3R pointmap pixel is measured (depth, smoke points) where its raw confidence is above this"}
  cameras:
    type: object
    additionalProperties: false
    default: {}
    description: CameraConfig fields; defaults, units and ranges are documented there (wildsmoke/cameras.py)
    properties:
      backend: {enum: [auto, dust3r, transforms, builtin], default: auto, description: "auto: dust3r if the scene has it, else transforms, else builtin"}
      min_points: {type: integer}
      max_points: {type: integer}
      target_points: {type: integer}
      mask_threshold: {type: number}
      point_frames: {type: integer}
      min_occupancy: {type: number}
      outlier_factor: {type: number}
      level_world: {type: boolean}
      seed: {type: integer}
      frame_points: {type: integer}
      conf_steps: {type: integer}
      consistency_vote: {type: number}
      consistency_dilate: {type: number}
      single_view_depth: {type: number}
      max_keyframes: {type: integer}
      feature_size: {type: integer}
      sift_features: {type: integer}
      sift_contrast: {type: number}
      mask_dilate: {type: number}
      border: {type: number}
      ratio_test: {type: number}
      match_window: {type: integer}
      ransac_px: {type: number}
      min_matches: {type: integer}
      min_parallax_px: {type: number}
      focal_min: {type: number}
      focal_max: {type: number}
      focal_steps: {type: integer}
      focal_prior: {type: number}
      focal_prior_sigma: {type: number}
      focal_tolerance: {type: number}
      search_keyframes: {type: integer}
      fallback_focal: {type: number}
      pnp_px: {type: number}
      min_pnp_points: {type: integer}
      huber_px: {type: number}
      ba_iterations: {type: integer}
      search_iterations: {type: integer}
      max_tracks: {type: integer}
      axis_views: {type: integer}
      silhouette_shrink: {type: number}
      strict: {type: boolean}
  views:
    type: object
    additionalProperties: false
    default: {}
    description: ViewsConfig fields; defaults, units and ranges are documented there (wildsmoke/views.py)
    properties:
      offsets: {items: {type: number}, minItems: 1, type: array}
      elevation_deg: {type: number}
      clip_length: {type: integer}
      decay: {type: number}
      min_weight: {type: number}
      silhouette_alpha: {type: number}
      silhouette_blur: {type: number}
      depth_spread: {type: number}
      sample_spacing: {type: number}
      max_samples: {type: integer}
      depth_radius: {type: number}
      initial_depth_radius: {type: number}
      depth_prior: {type: number}
  dehaze:
    type: object
    additionalProperties: false
    default: {}
    description: DehazeConfig fields; defaults, units and ranges are documented there (wildsmoke/dehaze.py)
    properties:
      weights: {type: string, minLength: 1, description: "official DehazeFormer-T checkpoint to start from ({'state_dict': ...}, module. prefixes)"}
      dark_patch: {type: integer}
      dark_top_fraction: {type: number}
      dcp_omega: {type: number}
      coarse_blur_px: {type: number}
      opacity_gain_min: {type: number}
      opacity_gain_max: {type: number}
      max_opacity: {type: number}
      scale_min: {type: number}
      scale_max: {type: number}
      smoke_shading: {type: number}
      clean_margin_px: {type: integer}
      smokes_per_crop: {type: integer}
      min_clean_fraction: {type: number}
      iterations: {type: integer}
      batch: {type: integer}
      crop: {type: integer}
      lr: {type: number}
      weight_decay: {type: number}
      grad_clip: {type: number}
      warmup: {type: integer}
      seed: {type: integer}
      inference_batch: {type: integer}
      flip_average: {type: boolean}
      reveal_window: {type: integer}
      reveal_align_px: {type: number}
      reveal_weight: {type: number}
      reveal_method: {type: string, enum: [depth, flow], description: "how the background behind the smoke is revealed - by the cameras' per-pixel depth where they carry one (DUSt3R), else by chained optical flow; or always by flow"}
      depth_reveal_weight: {type: number}
  extract:
    type: object
    additionalProperties: false
    default: {}
    properties:
      colour_prior: {type: number, minimum: 0, maximum: 1000, default: 1.0, description: "light smoke, and dense smoke's opacity: weight of (m - a S)^2, how far the smoke's grey may stray from the atmospheric light's (large - the paper's S = 1 - (I - A)/(I_clean - A))"}
      smoke_grey: {enum: [fit, atmospheric], default: fit, description: "the grey a the prior pulls towards - fitted to the video where the background's colours allow (else the atmospheric light's), or the atmospheric light's; dense smoke has no atmospheric light: its opacity is fitted only with `fit` (where the background allows), else it is the mask"}
      window_sigma_px: {type: number, minimum: 0, maximum: 16, default: 1.0, description: "light smoke, and dense smoke's opacity: Gaussian sigma (px) of the neighbourhood whose pixels S and m are fitted to (0 - the pixel alone)"}
      dense_reveal_window: {type: integer, minimum: 0, maximum: 10000, default: 32, description: "dense smoke: frames each way searched for the background behind the smoke, whose contrast with the frame gives the opacity (0 - only the push-pull fill from around the smoke)"}
      dense_reveal_method: {type: string, enum: [depth, flow], default: depth, description: "dense smoke: how the background behind it is found - by the cameras' per-pixel depth where they carry one (DUSt3R), else by chained optical flow; or always by flow"}
      dense_clean_margin_px: {type: integer, minimum: 0, maximum: 32, default: 3, description: "dense smoke: px the masks grow by before their complement counts as smoke-free background"}
  physical:
    type: object
    additionalProperties: false
    default: {}
    description: PhysicalConfig fields (wildsmoke/physical.py); `pbf` holds PBFConfig (wildsmoke/pbf.py)
    properties:
      copies_per_point: {type: integer}
      init_spread: {type: number}
      render_scale: {type: number}
      init_opacity: {type: number}
      first_frame_iterations: {type: integer}
      iterations_per_frame: {type: integer}
      first_position_lr: {type: number}
      position_lr: {type: number}
      color_lr: {type: number}
      opacity_lr: {type: number}
      buoyancy_lr: {type: number}
      buoyancy_init: {type: number}
      density_weight: {type: number}
      alpha_weight: {type: number}
      view_weight: {type: number}
      seed: {type: integer}
      pbf:
        type: object
        additionalProperties: false
        default: {}
        description: position-based fluids, FluidNexus defaults, PBF units
        properties:
          kernel_radius: {type: number}
          rest_density: {type: number}
          relaxation: {type: number}
          solver_iterations: {type: integer}
          dt: {type: number}
          max_neighbours: {type: integer}
          scorr_k: {type: number}
          scorr_n: {type: integer}
          scorr_dq: {type: number}
          gas_drag: {type: number}
          constraint_averaging: {type: boolean}
          unilateral: {type: boolean}
          gravity: {type: number}
          buoyancy_min: {type: number}
          buoyancy_max: {type: number}
  visual:
    type: object
    additionalProperties: false
    default: {}
    description: VisualConfig fields; defaults, units and ranges are documented there (wildsmoke/visual.py)
    properties:
      copies_per_point: {type: integer}
      init_spread: {type: number}
      init_scale: {type: number}
      init_opacity: {type: number}
      first_frame_iterations: {type: integer}
      iterations_per_frame: {type: integer}
      first_position_lr: {type: number}
      position_lr: {type: number}
      color_lr: {type: number}
      opacity_lr: {type: number}
      scale_lr: {type: number}
      rotation_lr: {type: number}
      alpha_weight: {type: number}
      view_weight: {type: number}
      fft_weight: {type: number}
      fft_warmup: {type: integer}
      perturb_dt_min: {type: integer}
      perturb_dt_max: {type: integer}
      seed: {type: integer}
  ablation:
    type: object
    additionalProperties: false
    default: {}
    description: the paper's ablation switches (Table 4), read by the physical and visual stages
    properties:
      extraction: {type: boolean, default: true, description: fit the extracted smoke (false - the raw grey frames)}
      point_init: {type: boolean, default: true, description: seed particles from the initial points (false - uniform in a cube)}
      perturbation: {type: boolean, default: true, description: local pose perturbation}
      multiview: {type: boolean, default: true, description: generated views join the loss}
  asset:
    type: object
    additionalProperties: false
    default: {}
    properties:
      grid_resolution: {type: integer, minimum: 4, maximum: 512, default: 64, description: grid cells along the longest axis of the asset's box}
  evaluate:
    type: object
    additionalProperties: false
    default: {}
    properties:
      gt_alpha_threshold: {type: number, minimum: 0, maximum: 1, default: 0.03, description: ground-truth opacity above which a pixel counts as smoke}
      view_frame_stride: {type: integer, minimum: 1, default: 2, description: score the novel views of every n-th frame (rendering the GT costs)}
$defs:
  path: {type: string, minLength: 1}
  pair:
    type: array
    items: {type: number}
    minItems: 2
    maxItems: 2
  synthetic:
    type: object
    additionalProperties: false
    required: [frames, size, seed, smoke]
    description: SceneSpec fields; defaults, units and ranges are documented there (wildsmoke/synthetic.py)
    properties:
      frames: {type: integer, minimum: 2}
      size: {type: integer, minimum: 16, maximum: 4096, description: px, square frames}
      seed: {type: integer, minimum: 0}
      fps: {type: number, exclusiveMinimum: 0}
      smoke: {enum: [light, dense]}
      density_scale: {type: number, exclusiveMinimum: 0}
      plumes: {enum: [1, 2]}
      source_radius: {type: number, exclusiveMinimum: 0, description: cells}
      source_start: {type: integer, description: "frame the source starts at (negative: before the clip)"}
      reference_frame: {type: integer, minimum: 0, description: "frame whose opacity gives the reference mask (smoke absent at first: a later one)"}
      source_stop: {type: [integer, "null"], description: "frame the source stops at (null: never)"}
      wind: {type: number, minimum: 0, description: side force, cells / frame^2}
      wind_angle_deg: {type: number}
      wind_turn_deg: {type: number}
      background: {enum: [photo, bright, sky, wall, grey, moving]}
      camera: {enum: [orbit, rising, handheld, static, dolly]}
      azimuth_deg: {$ref: "#/$defs/pair"}
      pitch_deg: {$ref: "#/$defs/pair"}
      radius: {$ref: "#/$defs/pair", description: world units, camera to the look-at point}
      target_height: {type: number}
      shake_deg: {type: number, minimum: 0}
      shake_units: {type: number, minimum: 0}
  vector3:
    type: array
    items: {type: number}
    minItems: 3
    maxItems: 3
  scenario:
    type: object
    additionalProperties: false
    properties:
      steps: {type: integer, minimum: 1, default: 100, description: solver steps}
      dt: {type: number, exclusiveMinimum: 0, default: 1.0, description: video frames per step}
      frame: {type: integer, minimum: 0, description: "asset frame to start from (default: the last training frame)"}
      padding: {type: integer, minimum: 0, maximum: 256, default: 8, description: cells of clean air added on every side of the asset grid}
      effects:
        type: object
        additionalProperties: false
        default: {}
        description: only the effects listed here are simulated
        properties:
          buoyancy:
            description: "asset (the learned value) or an upward acceleration in cells / frame^2 at the initial peak density"
            oneOf:
              - {const: asset}
              - {type: number}
          wind: {$ref: "#/$defs/vector3", description: "global constant acceleration, cells / frame^2 (the paper: [0.005, 0, 0])"}
          local_wind:
            type: object
            additionalProperties: false
            required: [force]
            properties:
              force: {$ref: "#/$defs/vector3", description: cells / frame^2}
              radius: {type: number, exclusiveMinimum: 0, default: 30, description: cells}
              centre: {$ref: "#/$defs/vector3", description: "cells from the simulation grid's corner (default: its centre)"}
          obstacle:
            type: object
            additionalProperties: false
            required: [centre]
            properties:
              centre: {$ref: "#/$defs/vector3", description: "cells from the simulation grid's corner"}
              radius: {type: number, exclusiveMinimum: 0, default: 10, description: cells}
      solver:
        type: object
        additionalProperties: false
        default: {}
        properties:
          boundary: {enum: [open, closed], default: open, description: all six sides of the simulation grid}
          advection: {enum: [maccormack, semi_lagrangian], default: maccormack, description: density advection}
          velocity_advection: {enum: [maccormack, semi_lagrangian], default: maccormack}
          limiter: {enum: [revert, clamp], default: revert, description: "MacCormack limiter: revert = semi-Lagrangian fallback, clamp = PhiFlow's"}
          cg_rel_tol: {type: number, exclusiveMinimum: 0, default: 1.0e-5, description: "pressure CG stops at |r| <= max(rel |b|, abs)"}
          cg_abs_tol: {type: number, minimum: 0, default: 1.0e-7}
          cg_max_iterations: {type: integer, minimum: 1, default: 1000}
          preconditioner: {enum: [multigrid, jacobi], default: multigrid, description: "CG's preconditioner: a multigrid V-cycle or the diagonal"}
          max_cfl: {type: number, exclusiveMinimum: 0, default: 1.0, description: steps whose CFL number exceeds this are split into substeps}
          conserve_mass: {type: boolean, default: true, description: "scale the advected density to the mass before the step less the outflow through open sides"}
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
      reference_mask: {$ref: "#/$defs/path", description: "png of the reference frame, nonzero = smoke"}
      reference_frame: {type: integer, minimum: 0, description: "frame (from 0) that reference_mask or box annotates, below frames.total; default 0"}
      box:
        description: "[x0, y0, x1, y1] around the smoke in the reference frame, source pixels (the SAM click)"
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
      transforms: {$ref: "#/$defs/path", description: "NeRF-style JSON of calibrated cameras (transform_matrix, camera_angle_x), the entry whose file_name is the video's"}
      masks: {$ref: "#/$defs/path", description: folder of png masks to import, one a frame in name order}
      views: {$ref: "#/$defs/path", description: folder of SV4D 2.0 mp4 outputs to import}
      gt: {$ref: "#/$defs/path", description: gt.npz ground truth (synthetic scenes)}
      simulate:
        type: object
        description: "simulation scenarios, by name: results/{scene}/sim/{name}.h5 (wildsmoke/simulation.py for the units)"
        propertyNames: {pattern: "^[A-Za-z][A-Za-z0-9_-]*$", not: {enum: [reconstruction, asset]}, description: "reconstruction is the asset's VDB sequence, asset the export rule's own input"}
        additionalProperties: {$ref: "#/$defs/scenario"}
