rule export:
    """Files for DCC tools: OpenVDB sequences of the reconstruction and of every scenario, PLY splats per frame."""
    input:
        unpack(simulation_outputs),
        asset=result("asset.h5"),
    output:
        done="results/{scene}/export.done",
        vdb=directory("results/{scene}/vdb"),
        ply=directory("results/{scene}/ply"),
    log:
        "logs/{scene}/export.log",
    threads: 1
    resources:
        mem_mb=job_resource("export", "mem_mb"),
        runtime=job_resource("export", "runtime"),
    params:
        code=script_digest("export"),
    script:
        "../scripts/export.py"


rule blender:
    """The asset in Blender, built headless by Blender (asked for, not in the default target): scene.blend, preview.png, report.json."""
    input:
        unpack(lambda wildcards: {f"sim_{name}": path for name, path in simulation_outputs(wildcards).items()}),
        asset=result("asset.h5"),
        frames=result("frames.h5"),
        done=result("export.done"),
        vdb="results/{scene}/vdb",
    output:
        blend="results/{scene}/blender/scene.blend",
        preview=report(
            "results/{scene}/blender/preview.png",
            caption="../report/blender_preview.rst",
            category="{scene}",
            subcategory="5 simulation and export",
        ),
        report="results/{scene}/blender/report.json",
    log:
        "logs/{scene}/blender.log",
    threads: 2
    resources:
        mem_mb=job_resource("blender", "mem_mb"),
        runtime=job_resource("blender", "runtime"),
    params:
        code=script_digest("blender"),
        scene_code=library_digest(Path(workflow.basedir) / "wildsmoke" / "io" / "blender_scene.py"),
    script:
        "../scripts/blender.py"
