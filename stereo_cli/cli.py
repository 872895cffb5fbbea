"""The `stereo-disp` command: a pair by default, plus batch, kitti and eval subcommands."""
from __future__ import annotations

import click

from stereo_cli.commands.bag_command import bag_command
from stereo_cli.commands.batch_command import batch_command
from stereo_cli.commands.calibrate_command import calibrate_command
from stereo_cli.commands.eval_command import eval_command
from stereo_cli.commands.kitti_command import kitti_command
from stereo_cli.commands.predict_command import predict_command
from stereo_cli.commands.video_command import video_command


class PairByDefault(click.Group):
    """`stereo-disp LEFT RIGHT ...` (options before the views too) means `stereo-disp predict
    LEFT RIGHT ...`."""

    def parse_args(self, ctx, args):
        own_options = {name for param in self.get_params(ctx) for name in param.opts}
        if args and args[0] not in self.commands and args[0] not in own_options:
            args = ["predict", *args]
        return super().parse_args(ctx, args)

    def main(self, *args, **kwargs):
        """A usage error is one line too (click would print the usage above it)."""
        if kwargs.get("standalone_mode") is False:
            return super().main(*args, **kwargs)
        try:
            # standalone_mode=None is as falsy as False, and the console script and CliRunner
            # pass no positional arguments: equivalent mutants
            return super().main(*args, standalone_mode=False, **kwargs)  # pragma: no mutate
        except click.UsageError as error:
            # click sets ctx on the errors of parsing and of commands: the fallback's mutants
            # cannot be reached
            where = error.ctx.command_path if error.ctx else "stereo-disp"  # pragma: no mutate
            click.echo(f"Error: {error.format_message()} (see {where} --help)", err=True)
            raise SystemExit(error.exit_code) from None
        except click.ClickException as error:
            error.show()
            raise SystemExit(error.exit_code) from None
        except click.Abort:
            click.echo("Aborted!", err=True)
            raise SystemExit(1) from None


@click.group(cls=PairByDefault, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="stereo-disp")
def main():
    """Disparity maps from stereo pairs, on the CPU (iResNet, CVPR 2018).

    \b
      stereo-disp LEFT RIGHT -o disp.png       one pair (+ disp_color.png)
      stereo-disp FRAME --sbs -o disp.png      one side-by-side frame
      stereo-disp L R --rectify CALIB -o d.png a raw pair, rectified first
      stereo-disp batch FOLDER -o OUT_DIR      every pair in a folder tree
      stereo-disp video IN.mp4 --sbs -o d.mp4  every frame of a stereo video
      stereo-disp kitti TESTING -o sub.zip     a KITTI submission
      stereo-disp eval PRED GT --benchmark B   devkit metrics
      stereo-disp calibrate BOARDS/ --board 9x6 --square 0.025 -o stereo.yml
                                               a rig's calibration from board views
    """


main.add_command(predict_command)
main.add_command(batch_command)
main.add_command(kitti_command)
main.add_command(eval_command)
main.add_command(video_command)
main.add_command(calibrate_command)
main.add_command(bag_command)
