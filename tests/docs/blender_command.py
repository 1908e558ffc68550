"""The docs test's stand-in for Blender's executable `blender` (which CI does not have; the docs say
so in install.md, "The `blender` command"): the bpy module with the MuscleRig add-on enabled, taking
the command-line options the docs use (`-b`, a .blend, `--python-expr`, `--python`, `-o`, `-f N`,
`-s`/`-e`, `-a`), applied in order as Blender applies them; and those a Flamenco Worker's Blender is
given (`-y`, `--python-exit-code N`, `--`: the rest is for the scripts, in sys.argv; tests/io/test_farm.py)."""

import os
import sys


def main(argv):
    import bpy
    from musclerig.blender import load_addon
    print(f"blender: MuscleRig add-on {load_addon().__name__}", file=sys.stderr)
    args = list(argv)
    scene = lambda: bpy.context.scene  # noqa: E731
    while args:
        a = args.pop(0)
        if a in ("-b", "--background", "-y", "--enable-autoexec"):
            continue
        if a == "--":  # Blender reads nothing after it
            break
        if a == "--python-exit-code":  # a script that raises ends this process with 1 anyway
            args.pop(0)
            continue
        if a.endswith(".blend") and not a.startswith("-"):
            bpy.ops.wm.open_mainfile(filepath=os.path.abspath(a))
        elif a == "--python-expr":
            exec(compile(args.pop(0), "<--python-expr>", "exec"), {"__name__": "__main__"})
        elif a in ("-P", "--python"):
            path = args.pop(0)
            exec(compile(open(path).read(), path, "exec"), {"__name__": "__main__", "__file__": path})
        elif a in ("-o", "--render-output"):
            scene().render.filepath = args.pop(0)
        elif a in ("-s", "--frame-start"):
            scene().frame_start = int(args.pop(0))
        elif a in ("-e", "--frame-end"):
            scene().frame_end = int(args.pop(0))
        elif a in ("-f", "--render-frame"):  # as Blender does: one frame rendered as an animation, numbered
            s = scene()
            frame, first, last = int(args.pop(0)), s.frame_start, s.frame_end
            s.frame_start = s.frame_end = frame
            bpy.ops.render.render(animation=True)
            s.frame_start, s.frame_end = first, last
        elif a in ("-a", "--render-anim"):
            bpy.ops.render.render(animation=True)
        else:
            print(f"blender: the docs' blender command does not take '{a}'", file=sys.stderr)
            return 2
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))  # an error: its traceback, exit 1; it ends by itself (MuscleRig unregisters at exit)
