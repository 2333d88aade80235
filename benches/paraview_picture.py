"""The picture of docs/howto/paraview.md: a 5 x 5 x 5 block crushed to 100,000 tetrahedra
(seed 0), exported by `Sample.to_vtk`, read back by VTK's own reader and rendered off-screen
by VTK, coloured by size order, with one corner of the block clipped away to show the inside.

    python benches/paraview_picture.py [--out docs/paraview-block.png] [--tetrahedra 100000]

The rendering needs VTK's off-screen support: the ``vtk`` wheel renders through EGL where the
machine has an EGL driver (``VTK_DEFAULT_OPENGL_WINDOW=vtkEGLRenderWindow`` picks it without
trying an X display first), else through X (under ``xvfb-run`` on a machine without one).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import vtk

from fractalcrush import Sample


def colour_table(top: int) -> vtk.vtkLookupTable:
    """One colour per size order 0 … top, from matplotlib's viridis (as Figure 12's)."""
    from matplotlib import colormaps

    cmap = colormaps["viridis"].resampled(top + 1)
    lut = vtk.vtkLookupTable()
    lut.SetNumberOfTableValues(top + 1)
    lut.SetTableRange(-0.5, top + 0.5)
    for r in range(top + 1):
        lut.SetTableValue(r, *cmap(r))
    lut.Build()
    return lut


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", type=Path, default=Path("docs/paraview-block.png"))
    p.add_argument("--tetrahedra", type=int, default=100_000)
    p.add_argument("--size", default="900x700", help="pixels, WIDTHxHEIGHT")
    args = p.parse_args()
    width, height = (int(v) for v in args.size.split("x"))

    s = Sample((5, 5, 5), m=5.0, a=4.0, seed=0)
    s.compress(until_triangles=args.tetrahedra)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "block.vtu"
        s.to_vtk(path)
        reader = vtk.vtkXMLUnstructuredGridReader()
        reader.SetFileName(str(path))
        reader.Update()
    grid = reader.GetOutput()
    grid.GetCellData().SetActiveScalars("size_order")
    top = int(grid.GetCellData().GetArray("size_order").GetRange()[1])

    # The corner x > 2.5, y < 2.5, z > 2.5 of the block (the one facing the camera) clipped
    # away: the three cut faces are sections through the grains, as in docs/three-d.md.
    corner = vtk.vtkBox()
    corner.SetBounds(2.5, 6.0, -1.0, 2.5, 2.5, 6.0)
    cut = vtk.vtkTableBasedClipDataSet()
    cut.SetInputData(grid)
    cut.SetClipFunction(corner)  # (keeps where the box's function is > 0: outside it)
    surface = vtk.vtkDataSetSurfaceFilter()
    surface.SetInputConnection(cut.GetOutputPort())

    lut = colour_table(top)
    mapper = vtk.vtkDataSetMapper()
    mapper.SetInputConnection(surface.GetOutputPort())
    mapper.SetScalarModeToUseCellData()
    mapper.SetLookupTable(lut)
    mapper.SetScalarRange(-0.5, top + 0.5)
    actor = vtk.vtkActor()
    actor.SetMapper(mapper)
    actor.GetProperty().EdgeVisibilityOn()
    actor.GetProperty().SetEdgeColor(0.2, 0.2, 0.2)
    actor.GetProperty().SetAmbient(0.35)  # (the faces away from the light stay legible)
    actor.GetProperty().SetDiffuse(0.65)

    bar = vtk.vtkScalarBarActor()
    bar.SetLookupTable(lut)
    bar.SetTitle("size order r")
    labels = vtk.vtkDoubleArray()
    for r in range(0, top + 1, 2):
        labels.InsertNextValue(r)
    bar.SetUseCustomLabels(True)
    bar.SetCustomLabels(labels)
    bar.SetLabelFormat("%.0f")
    bar.SetUnconstrainedFontSize(True)
    bar.SetBarRatio(0.3)
    bar.SetWidth(0.12)
    bar.SetHeight(0.7)
    bar.SetPosition(0.86, 0.15)
    for text in (bar.GetTitleTextProperty(), bar.GetLabelTextProperty()):
        text.SetColor(0.1, 0.1, 0.1)
        text.SetFontSize(16)
        text.BoldOff()
        text.ItalicOff()
        text.ShadowOff()

    renderer = vtk.vtkRenderer()
    renderer.SetBackground(1.0, 1.0, 1.0)
    renderer.AddActor(actor)
    renderer.AddViewProp(bar)
    camera = renderer.GetActiveCamera()
    camera.SetFocalPoint(2.5, 2.5, 2.5)
    camera.SetPosition(15.0, -9.0, 11.0)
    camera.SetViewUp(0.0, 0.0, 1.0)
    renderer.ResetCamera()
    camera.Zoom(1.15)

    window = vtk.vtkRenderWindow()
    window.SetOffScreenRendering(True)
    window.SetSize(width, height)
    window.AddRenderer(renderer)
    window.Render()
    image = vtk.vtkWindowToImageFilter()
    image.SetInput(window)
    image.Update()
    writer = vtk.vtkPNGWriter()
    writer.SetFileName(str(args.out))
    writer.SetInputConnection(image.GetOutputPort())
    writer.Write()
    print(
        f"wrote {args.out}: {s.n_in_sample:,} tetrahedra, size orders 0-{top}, "
        f"rendered by {window.GetClassName()}"
    )


if __name__ == "__main__":
    main()
