"""`tsnav scene …`: look at a generated house."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import typer
from rich.console import Console
from rich.table import Table

app = typer.Typer(help="Generate and inspect houses.", no_args_is_help=True)
console = Console()


@app.command("show")
def show(
    scene: str = typer.Argument(..., help="A house seed (0..2147483647) or a house JSON file."),
    out: Path = typer.Option(Path("scene"), "--out", "-o", help="Folder for the files."),
    pose: str | None = typer.Option(
        None, "--pose", help="Agent pose X,Y,HEADING (metres, metres, degrees anticlockwise from +x)."
    ),
    ppm: int = typer.Option(60, help="Pixels per metre of the top-down map."),
) -> None:
    """Write a house's MJCF, a labelled top-down map and a panorama strip from a pose.

    Example: [bold]tsnav scene show 17 --out runs/house17 --pose 3.5,2.0,90[/]
    """
    from tsnav.services.sim.mjcf import house_to_mjcf
    from tsnav.services.sim.scenes import default_pose, load_scene, parse_pose
    from tsnav.services.sim.world import World
    from tsnav.world.topdown import draw_house, panorama_strip

    house = load_scene(scene)
    world = World(house)
    x, y, heading = parse_pose(pose) if pose else default_pose(world)
    world.reset(x, y, heading)
    out.mkdir(parents=True, exist_ok=True)
    (out / "house.xml").write_text(house_to_mjcf(house, world.cfg))
    (out / "house.json").write_text(json.dumps(house.to_dict(), indent=1))
    canvas = draw_house(house, ppm)
    canvas.agent(x, y, heading)
    cv2.imwrite(str(out / "map.png"), canvas.bgr())
    pano = world.panorama()
    cv2.imwrite(str(out / "panorama.png"), cv2.cvtColor(panorama_strip(pano.rgb), cv2.COLOR_RGB2BGR))
    world.close()

    table = Table(title=f"house {house.seed} (generator {house.generator_version})")
    for col in ("room", "type", "size (m)", "objects"):
        table.add_column(col)
    for room in house.rooms:
        names = sorted({o.category.replace("_", " ") for o in house.objects if o.room == room.id})
        table.add_row(
            str(room.id), room.name, f"{room.rect.width:.1f} x {room.rect.depth:.1f}", ", ".join(names)
        )
    console.print(table)
    console.print(
        f"{len(house.rooms)} rooms, {len(house.doors)} doorways, {len(house.objects)} objects, "
        f"{world.model.ngeom} geoms; agent at ({x:.2f}, {y:.2f}) heading {heading * 57.2958:.0f} deg"
    )
    console.print(f"wrote {out}/house.xml, house.json, map.png, panorama.png")
