// Our own minimal ARIA client for trying the emulator by hand (not part of the project).
#include "Aria/Aria.h"
#include <cstdio>
#include <cstdlib>
int main(int argc, char** argv) {
  Aria::init();
  int port = argc > 1 ? atoi(argv[1]) : 8101;
  double v = argc > 2 ? atof(argv[2]) : 200.0;     // mm/s
  double w = argc > 3 ? atof(argv[3]) : 10.0;      // deg/s
  int ms = argc > 4 ? atoi(argv[4]) : 3000;
  ArTcpConnection con;
  if (con.open("127.0.0.1", port) != 0) { printf("RESULT open failed\n"); return 1; }
  ArRobot robot;
  robot.setDeviceConnection(&con);
  if (!robot.blockingConnect()) { printf("RESULT connect failed\n"); return 2; }
  printf("RESULT connected name=%s type=%s subtype=%s\n", robot.getName(), robot.getRobotType(), robot.getRobotSubType());
  robot.runAsync(true);
  robot.lock(); robot.enableMotors(); robot.setVel(v); robot.setRotVel(w); robot.unlock();
  ArUtil::sleep(ms);
  robot.lock();
  printf("RESULT pose x=%.1f y=%.1f th=%.2f vel=%.1f rotvel=%.2f motors=%d\n", robot.getX(), robot.getY(), robot.getTh(), robot.getVel(), robot.getRotVel(), robot.areMotorsEnabled());
  robot.stop(); robot.unlock();
  ArUtil::sleep(2500);
  robot.lock();
  printf("RESULT stopped x=%.1f y=%.1f th=%.3f vel=%.1f rotvel=%.2f\n", robot.getX(), robot.getY(), robot.getTh(), robot.getVel(), robot.getRotVel());
  robot.unlock();
  robot.stopRunning(true);
  robot.waitForRunExit();
  Aria::exit(0);
  return 0;
}
